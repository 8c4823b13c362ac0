"""spacegen's generated trunk_acc against Pinocchio and biorbd, side by side in one run.

Run: .venv/bin/python benchmarks/bench_vs_libraries.py [--quick] [--models gymnast,two_link,talos] [--native]

For each model (the gymnast, two_link, and the talos humanoid of example-robot-data,
imported from its URDF), on the same seeded states, in the same run, interleaved
round by round:

- spacegen's generated C trunk_acc (gcc -O2);
- Pinocchio C++ (-O3 -DNDEBUG), the root acceleration for prescribed joint
  accelerations by two routes (crba + rnea, and rnea + the composite inertia of
  the whole tree at the root), from the model Pinocchio's own URDF parser makes
  (the original URDF for talos, our exported URDF for the others);
- biorbd_casadi's ForwardDynamicsFreeFloatingBase on our exported bioMod,
  expanded to SX, CasADi-generated C (gcc -O2);
- our own CasADi SX trunk_acc (generator.emit.casadi), CasADi-generated C (gcc -O2);
- the two CasADi Functions called from Python, and their instruction counts.

Every code's results are checked against the numeric reference on every state.
Figures are medians over rounds of each round's best of REPEATS runs; ratios
(time / spacegen C) are medians over rounds of the ratio within a round. The Pinocchio
binary is built once and cached in ~/.cache/spacegen/bench (about a minute).
Writes the section between the libraries markers of BENCHMARKS.md.

``--native`` adds -march=native to every code's flags (Pinocchio's too, built and
cached apart) and writes its own section (the libraries-native markers): what this
CPU's instruction set (FMA, wider and more vector registers) changes.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import shutil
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
from generator import build, reference  # noqa: E402
from generator.interop import biomod as bio  # noqa: E402
from generator.interop import biorbd as biorbd_root  # noqa: E402
from generator.interop.pin_urdf import PinURDF, example_robot  # noqa: E402
from generator.interop.urdf import export_urdf, import_urdf  # noqa: E402
from generator.model import load_model  # noqa: E402
from generator.pipeline import generate  # noqa: E402

BEGIN, END = "<!-- libraries:begin -->", "<!-- libraries:end -->"
HERE = Path(__file__).resolve().parent
N_STATES = 64
CHECK_TOL = 1e-9
REPEATS = 5
"""Runs of each code back to back in a round; the round keeps each one's best."""
PIN_FLAGS = ["-std=c++17", "-O3", "-DNDEBUG", "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
             "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12"]
C_FLAGS = ["-std=c99", "-O2"]


def say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run(cmd, **kw) -> str:
    res = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if res.returncode != 0:
        raise SystemExit(f"command failed: {' '.join(map(str, cmd))}\n{res.stderr[-4000:]}")
    return res.stdout


def cmeel_prefix() -> Path:
    """Where the pin wheel keeps Pinocchio's headers and libraries (and cmeel-eigen Eigen's)."""
    import pinocchio as pin

    for parent in Path(pin.__file__).resolve().parents:
        if (parent / "cmeel.prefix" / "include" / "pinocchio").is_dir():
            return parent / "cmeel.prefix"
    raise SystemExit("cannot find Pinocchio's C++ headers (the cmeel.prefix of the pin wheel)")


def pinocchio_binary(flags: list[str] | None = None) -> Path:
    """The Pinocchio harness, built once per source, flags (default: PIN_FLAGS) and version (cached)."""
    import pinocchio as pin

    flags = PIN_FLAGS if flags is None else flags

    prefix = cmeel_prefix()
    if not (prefix / "include" / "eigen3" / "Eigen").is_dir():
        raise SystemExit(f"no Eigen headers in {prefix / 'include' / 'eigen3'} (pip install cmeel-eigen)")
    src = HERE / "bench_lib_pinocchio.cpp"
    cxx = shutil.which("g++") or shutil.which("c++")
    if not cxx:
        raise SystemExit("no C++ compiler (g++) found")
    key = hashlib.sha256(src.read_bytes() + " ".join(flags + [cxx, pin.__version__, str(prefix)]).encode())
    target = build.cache_dir() / "bench" / key.hexdigest()[:20] / "bench_lib_pinocchio"
    if target.exists():
        return target
    target.parent.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=target.parent.parent))
    say("building the Pinocchio harness (about a minute, cached afterwards) ...")
    try:
        run([cxx, *flags, f"-I{prefix / 'include'}", f"-I{prefix / 'include' / 'eigen3'}", src,
             "-o", tmp / "bench_lib_pinocchio", f"-L{prefix / 'lib'}", f"-Wl,-rpath,{prefix / 'lib'}",
             "-lpinocchio_default"])
        try:
            tmp.rename(target.parent)
        except OSError:
            if not target.exists():
                raise
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return target


PIN_TYPES = {"JointModelFreeFlyer": "FF", "JointModelRX": "RX", "JointModelRY": "RY", "JointModelRZ": "RZ",
             "JointModelRUBX": "RUBX", "JointModelRUBY": "RUBY", "JointModelRUBZ": "RUBZ",
             "JointModelRevoluteUnaligned": "RU", "JointModelRevoluteUnboundedUnaligned": "RUBU",
             "JointModelPX": "PX", "JointModelPY": "PY", "JointModelPZ": "PZ",
             "JointModelPrismaticUnaligned": "PU"}


def pin_dump(pm):
    """(text for the C++ harness, the same model rebuilt in Python with bounded revolute joints)."""
    import pinocchio as pin

    lines = [str(pm.njoints - 1)]
    pm2 = pin.Model()
    pm2.gravity = pm.gravity
    for i in range(1, pm.njoints):
        jm = pm.joints[i]
        code = PIN_TYPES.get(jm.shortname())
        if code is None:
            raise SystemExit(f"Pinocchio joint {pm.names[i]}: type {jm.shortname()} not handled by the harness")
        axis = np.asarray(jm.extract().axis, float) if code in ("RU", "RUBU", "PU") else np.zeros(3)
        M = pm.jointPlacements[i]
        Y = pm.inertias[i]
        nums = [*axis, *np.asarray(M.rotation).ravel(), *M.translation, Y.mass, *Y.lever, *np.asarray(Y.inertia).ravel()]
        lines.append(f"{pm.parents[i]} {code} " + " ".join(repr(float(x)) for x in nums))
        kind = {"RUBX": "RX", "RUBY": "RY", "RUBZ": "RZ", "RUBU": "RU"}.get(code, code)
        if kind == "RU":
            jm2 = pin.JointModelRevoluteUnaligned(*axis)
        elif kind == "PU":
            jm2 = pin.JointModelPrismaticUnaligned(*axis)
        else:
            jm2 = {"FF": pin.JointModelFreeFlyer, "RX": pin.JointModelRX, "RY": pin.JointModelRY,
                   "RZ": pin.JointModelRZ, "PX": pin.JointModelPX, "PY": pin.JointModelPY,
                   "PZ": pin.JointModelPZ}[kind]()
        jid = pm2.addJoint(pm.parents[i], jm2, M, pm.names[i])
        pm2.appendBodyToJoint(jid, Y, pin.SE3.Identity())
    g = pm.gravity.linear
    lines.append(" ".join(repr(float(x)) for x in g))
    return "\n".join(lines) + "\n", pm2


def casadi_c(fn, folder: Path, name: str) -> Path:
    """Generate C for a CasADi Function (renamed ``name``) and return the source path."""
    import casadi as ca

    ins = fn.sx_in() if fn.is_a("SXFunction") else fn.mx_in()
    f = ca.Function(name, ins, fn.call(ins), fn.name_in(), fn.name_out())
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    cg.add(f)
    cg.generate(str(folder) + os.sep)
    return folder / f"{name}.c"


def calls_for(ns_per_call: float, seconds: float) -> int:
    return max(200, int(seconds * 1e9 / max(ns_per_call, 1.0)))


class Code:
    """One timed executable: argv without CALLS/REPEATS; parses its ns lines."""

    def __init__(self, label, exe, before, after, routes=None):
        self.label, self.exe, self.before, self.after = label, exe, before, after
        self.routes = routes or [label]
        self.times: dict[str, list[float]] = {r: [] for r in self.routes}
        self.calls = 1000

    def once(self, calls: int, repeats: int = 1) -> dict[str, list[float]]:
        out = run([self.exe, *self.before, calls, repeats, *self.after])
        got: dict[str, list[float]] = {r: [] for r in self.routes}
        for line in out.split("\n"):
            parts = line.split()
            if len(parts) == 1:
                got[self.routes[0]].append(float(parts[0]))
            elif len(parts) == 2:
                got[parts[0]].append(float(parts[1]))
        return got


def python_call_us(f, args, repeats: int) -> float:
    """Median over repeats of the mean time of one numeric call from Python, microseconds:
    ``f.call`` on inputs already converted to casadi.DM."""
    import casadi as ca

    dms = [[ca.DM(np.asarray(x, float).reshape(-1, 1)) for x in a] for a in args]
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in dms:
            f.call(a)
        out.append((time.perf_counter() - t0) / len(dms) * 1e6)
    return statistics.median(out)


def rel(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - b)) / max(np.max(np.abs(b)), 1e-300))


def bench_model(key: str, work: Path, rounds: int, seconds: float, pin_exe: Path) -> dict:
    from generator.emit import casadi as emit_casadi

    folder = work / key
    folder.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    if key == "talos":
        urdf = example_robot("talos")
        model = import_urdf(urdf).model
        source = f"example-robot-data {urdf.name}, imported from its URDF"
    else:
        model = load_model(key)
        urdf = folder / f"{key}.urdf"
        urdf.write_text(export_urdf(model)[0])
        source = "bundled model; Pinocchio reads our exported URDF"
    say(f"[{key}] generating C ({model.nq} coordinates, {len(model.bodies)} bodies) ...")
    gen = generate(model)
    gen_s = time.perf_counter() - t0

    # states: seeded, away from the Euler-angle singularity of biorbd's root coordinates
    rng = np.random.default_rng(2024)
    states = []
    while len(states) < N_STATES:
        st = reference.random_state(model, rng)
        st.p = None
        if abs(math.cos(biorbd_root.root_state(st.M01, st.W01)[0][4])) > 0.2:
            states.append(st)
    ref = np.array([reference.evaluate(model, st).dW01 for st in states])

    # --- spacegen C
    for name, text in gen.files.items():
        if isinstance(text, str) and name.endswith((".c", ".h")):
            (folder / name).write_text(text)
    up = model.name.upper()
    ours_exe = folder / "bench_ours"
    run(["gcc", *C_FLAGS, f'-DMODEL_HEADER="{model.name}.h"', f"-DTRUNK_ACC={model.name}_trunk_acc",
         f"-DNQ={up}_NQ", f"-DNP={up}_NP", "-I", folder, HERE / "bench_lib_ours.c", folder / f"{model.name}.c",
         "-o", ours_exe, "-lm"])
    np.concatenate([np.concatenate([st.M01.ravel(), st.W01, st.q, st.qd, st.qdd]) for st in states]).tofile(
        folder / "ours.bin")

    # --- Pinocchio (its own URDF parser), the model rebuilt in C++
    pm = PinURDF(urdf, model).pm
    dump, pm2 = pin_dump(pm)
    (folder / "pin_model.txt").write_text(dump)
    pu = PinURDF(None, model, pin_model=pm2)
    pin_states = []
    for st in states:
        q, v, a = pu.configuration(st)
        pin_states.append(np.concatenate([q, v, a]))
    np.concatenate(pin_states).tofile(folder / "pin.bin")
    assert rel(pu.trunk_acc(states[0]), ref[0]) < CHECK_TOL

    # --- biorbd: exported bioMod, ForwardDynamicsFreeFloatingBase, expanded to SX
    biomod = folder / f"{key}.bioMod"
    biomod.write_text(bio.export_biomod(model)[0])
    bio_mx, bm = biorbd_root.biorbd_forward_dynamics(biomod)
    bio_sx = bio_mx.expand()
    bio_args = []
    for st in states:
        q6, qd6 = biorbd_root.root_state(st.M01, st.W01)
        bio_args.append((np.concatenate([q6, st.q]), np.concatenate([qd6, st.qd]), st.qdd))
    np.concatenate([np.concatenate(a) for a in bio_args]).tofile(folder / "biorbd.bin")
    bio_src = casadi_c(bio_sx, folder, "biorbd_fd")
    bio_exe = folder / "bench_biorbd"
    say(f"[{key}] compiling the CasADi C of biorbd ({bio_src.stat().st_size // 1024} KiB) ...")
    run(["gcc", *C_FLAGS, "-DFUNC=biorbd_fd", HERE / "bench_lib_casadi.c", bio_src, "-o", bio_exe, "-lm"])

    # --- our CasADi SX function
    module = emit_casadi.load_module(emit_casadi.render_module(model, gen.functions), f"{model.name}_casadi")
    ours_sx = module.trunk_acc()
    p_default = model.default_parameters()
    cas_args = [(st.M01.ravel(), st.W01, st.q, st.qd, st.qdd, p_default) for st in states]
    np.concatenate([np.concatenate(a) for a in cas_args]).tofile(folder / "casadi_ours.bin")
    cas_src = casadi_c(ours_sx, folder, "spacegen_fd")
    cas_exe = folder / "bench_casadi_ours"
    run(["gcc", *C_FLAGS, "-DFUNC=spacegen_fd", HERE / "bench_lib_casadi.c", cas_src, "-o", cas_exe, "-lm"])

    n = str(N_STATES)
    codes = [
        Code("spacegen C", ours_exe, [folder / "ours.bin", n], [folder / "out_ours.bin"]),
        Code("Pinocchio", pin_exe, [folder / "pin_model.txt", folder / "pin.bin", n], [folder / "out_pin.bin"],
             routes=["crba_rnea", "rnea_composite"]),
        Code("biorbd CasADi C", bio_exe, [folder / "biorbd.bin", n], [folder / "out_biorbd.bin"]),
        Code("spacegen CasADi C", cas_exe, [folder / "casadi_ours.bin", n], [folder / "out_casadi_ours.bin"]),
    ]
    for c in codes:                        # calibrate: about `seconds` per run of REPEATS
        first = c.once(200, 1)
        c.calls = calls_for(max(min(v) for v in first.values()) * len(c.routes), seconds / REPEATS)
    say(f"[{key}] timing, {rounds} interleaved rounds ...")
    for r in range(rounds):
        for c in codes:
            for route, values in c.once(c.calls, REPEATS).items():
                c.times[route].append(min(values))

    # --- check every code's results on every state
    errors = {"spacegen C": rel(np.fromfile(folder / "out_ours.bin").reshape(-1, 6), ref)}
    pin_out = np.fromfile(folder / "out_pin.bin").reshape(-1, 12)
    for k, route in enumerate(("crba_rnea", "rnea_composite")):
        a = pin_out[:, 6 * k:6 * k + 6]
        errors[route] = rel(np.concatenate([a[:, 3:], a[:, :3]], axis=1), ref)
    bio_out = np.fromfile(folder / "out_biorbd.bin").reshape(-1, 6)
    errors["biorbd CasADi C"] = rel(np.array([biorbd_root.trunk_acc_from_root(a[0][:6], a[1][:6], o)
                                              for a, o in zip(bio_args, bio_out)]), ref)
    errors["spacegen CasADi C"] = rel(np.fromfile(folder / "out_casadi_ours.bin").reshape(-1, 6), ref)
    bad = {k: v for k, v in errors.items() if not v < CHECK_TOL}
    if bad:
        raise SystemExit(f"[{key}] results differ from the reference: {bad}")

    per_round = {route: v for c in codes for route, v in c.times.items()}
    times = {route: statistics.median(v) for route, v in per_round.items()}
    within = {route: [a / b for a, b in zip(v, per_round["spacegen C"])] for route, v in per_round.items()}
    ratios = {route: statistics.median(v) for route, v in within.items()}
    spread = {route: (min(v), max(v)) for route, v in within.items()}
    py_reps = max(3, rounds)
    py = {"spacegen SX": python_call_us(ours_sx, cas_args, py_reps),
          "biorbd SX (expanded)": python_call_us(bio_sx, bio_args, py_reps),
          "biorbd MX": python_call_us(bio_mx, bio_args[:16], py_reps)}
    instr = {"spacegen SX": ours_sx.n_instructions(), "biorbd SX (expanded)": bio_sx.n_instructions(),
             "biorbd MX": bio_mx.n_instructions()}
    return {"key": key, "model": model, "source": source, "times": times, "ratios": ratios, "spread": spread,
            "errors": errors, "python_us": py, "instructions": instr, "flops": gen.ops["trunk_acc"].flops, "gen_s": gen_s,
            "biorbd_nq": bm.nbQ(), "pin_nv": pm.nv, "pin_njoints": pm.njoints - 1}


def machine() -> dict[str, str]:
    return host(("pin", "biorbd-casadi", "casadi", "numpy", "sympy", "example-robot-data", "cmeel-eigen"),
                ("gcc", "g++"))


LABELS = {"spacegen C": "spacegen generated C `trunk_acc` (gcc {c})",
          "crba_rnea": "Pinocchio C++: `crba` + `rnea` + 6x6 Cholesky",
          "rnea_composite": "Pinocchio C++: `rnea` + root composite inertia + 6x6 Cholesky",
          "biorbd CasADi C": "biorbd_casadi `ForwardDynamicsFreeFloatingBase`, SX-expanded, CasADi C (gcc {c})",
          "spacegen CasADi C": "spacegen CasADi SX `trunk_acc`, CasADi C (gcc {c})"}


def label(k: str) -> str:
    return LABELS[k].format(c=" ".join(C_FLAGS[1:]))


def _fastest_pin(ratio: dict[str, float]) -> str:
    return min(("crba_rnea", "rnea_composite"), key=lambda k: ratio[k])


def _rounds(lo_hi: tuple[float, float]) -> str:
    return f"{lo_hi[0]:.1f}x to {lo_hi[1]:.1f}x in single rounds"


def native() -> bool:
    return "-march=native" in C_FLAGS


def report(results: list[dict], info: dict, rounds: int) -> str:
    lines = [f"Run on {time.strftime('%Y-%m-%d')}: {info['cpu']}, {info['cores']} cores, {info['os']}; "
             f"Python {info['python']}; {info['gcc']}; {info['g++']}; pin (Pinocchio) {info['pin']}, "
             f"biorbd-casadi {info['biorbd-casadi']}, casadi {info['casadi']}, cmeel-eigen {info['cmeel-eigen']}, "
             f"example-robot-data {info['example-robot-data']}, numpy {info['numpy']}, "
             f"sympy {info['sympy']}.",
             "",
             f"Same model, the same {N_STATES} seeded states, one run; the codes run interleaved, {rounds} rounds. "
             f"In a round each code runs {REPEATS} times back to back and keeps its best mean time per call; a figure "
             "is the median over rounds of those bests, and `time / spacegen C` the median over rounds of the ratio "
             "within a round (the machine is shared and noisy; its bursts hit the codes of one round alike). "
             "Each code gets its own native inputs, prepared beforehand (Pinocchio: q with a quaternion, "
             "local root velocity; biorbd: Euler-angle root coordinates). Every code's results were checked "
             f"against spacegen's numeric reference on every state (largest relative error shown; all < {CHECK_TOL:g}). "
             f"Pinocchio is compiled with {' '.join(PIN_FLAGS[1:3])} (header-only instantiation), on the model that "
             "its own URDF parser makes (continuous joints as bounded revolute ones); "
             + ("every code is compiled with -march=native, for this CPU's instruction set. " if native() else
                "no code uses -march=native. ") +
             "`time / spacegen C` is how many times longer a call takes than spacegen's generated C.", "",
             "Pinocchio routes for the root acceleration with prescribed joint accelerations: "
             "(1) `crba` for M(q), `rnea(q, v, [0, qdd])` for the bias, then M[:6,:6] a_root = -tau[:6] "
             "(as generator/interop/pinocchio.py); (2) the same `rnea`, then the composite inertia of the whole tree "
             "at the root accumulated from `data.liMi` and `model.inertias` (crba's backward pass without its "
             "columns), then the 6x6 solve. The second is the fastest route found; `aba` does not apply "
             "(the joint torques are unknown), and ccrba / computeCentroidalMap compute the whole centroidal "
             "map, more than the composite inertia.", ""]
    for r in results:
        m = r["model"]
        t, ratio = r["times"], r["ratios"]
        fastest_pin = _fastest_pin(ratio)
        lines += [f"### {r['key']} ({len(m.bodies)} bodies, {m.nq} joint coordinates; {r['source']})", "",
                  f"Generation {r['gen_s']:.1f} s; `trunk_acc` {r['flops']} flops. Pinocchio: {r['pin_njoints']} joints, "
                  f"nv = {r['pin_nv']}; biorbd: nQ = {r['biorbd_nq']}.", "",
                  "| code | ns per call | time / spacegen C | largest rel. error |", "|---|---|---|---|"]
        for k in ("spacegen C", "crba_rnea", "rnea_composite", "biorbd CasADi C", "spacegen CasADi C"):
            lines.append(f"| {label(k)} | {t[k]:.0f} | {ratio[k]:.2f} | {r['errors'][k]:.1e} |")
        lines += ["", f"Fastest Pinocchio route: {label(fastest_pin).split(': ', 1)[1]}.", "",
                  "| CasADi Function | n_instructions | call from Python (us, median; `f.call` on DM inputs) |", "|---|---|---|"]
        for k in ("spacegen SX", "biorbd SX (expanded)", "biorbd MX"):
            lines.append(f"| {k} | {r['instructions'][k]} | {r['python_us'][k]:.1f} |")
        lines.append("")
    lines += ["The Python call times are dominated by CasADi's per-call overhead (it grows with the number "
              "of inputs: ours has six, biorbd's three); the instruction count is the measure of the work.", ""]
    gym = next((r for r in results if r["key"] == "gymnast"), None)
    if gym:
        ratio, spread = gym["ratios"], gym["spread"]
        pin_route = _fastest_pin(ratio)
        pin_ratio, bio_ratio = ratio[pin_route], ratio["biorbd CasADi C"]
        lines += ["### Targets (gymnast)" + (", every code with -march=native" if native() else ""), "",
                  f"- generated C at least 5x faster than Pinocchio: **{pin_ratio:.1f}x** "
                  f"({'met' if pin_ratio >= 5 else 'not met'}; {_rounds(spread[pin_route])});",
                  f"- at least 3x faster than biorbd's CasADi-generated C: **{bio_ratio:.1f}x** "
                  f"({'met' if bio_ratio >= 3 else 'not met'}; {_rounds(spread['biorbd CasADi C'])}).", ""]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 rounds of 0.05 s runs instead of 9 of 0.2 s")
    ap.add_argument("--models", default="gymnast,two_link,talos", help="comma-separated: gymnast, two_link, talos")
    ap.add_argument("--no-write", action="store_true", help="print only; leave BENCHMARKS.md alone")
    ap.add_argument("--work", help="keep the generated sources, binaries and state files in this folder")
    ap.add_argument("--native", action="store_true", help="every code with -march=native (its own section)")
    args = ap.parse_args()
    begin, end, title = BEGIN, END, "Against Pinocchio and biorbd"
    if args.native:
        C_FLAGS.append("-march=native")
        PIN_FLAGS.append("-march=native")
        begin, end = "<!-- libraries-native:begin -->", "<!-- libraries-native:end -->"
        title = "Against Pinocchio and biorbd, every code with -march=native"
    rounds, seconds = (3, 0.05) if args.quick else (9, 0.2)
    pin_exe = pinocchio_binary()
    info = machine()
    results = []
    with tempfile.TemporaryDirectory(prefix="spacegen-bench-") as d:
        work = Path(args.work) if args.work else Path(d)
        work.mkdir(parents=True, exist_ok=True)
        for key in args.models.split(","):
            results.append(bench_model(key.strip(), work, rounds, seconds, pin_exe))
    text = report(results, info, rounds)
    print(text)
    if not args.no_write:
        cmd = ".venv/bin/python benchmarks/bench_vs_libraries.py" + (" --native" if args.native else "")
        write_section(begin, end, f"## {title}\n\nCommand: `{cmd}`\n\n{text}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
