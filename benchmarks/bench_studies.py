"""Benchmark of studies on Dask (spacegen sweep, generator.studies).

Run: .venv/bin/python benchmarks/bench_studies.py [--repeats 3] [--no-write]

Measures, side by side in one run:
- flights/s of the chunk runner in one process (``flights.run_flights``: the flights one
  after the other through ``simulate.simulate``, no Dask);
- flights/s of the same flights through ``studies.run`` on a LocalCluster of 2 workers
  (chunks of 50 flights; the part files written and combined, as ``spacegen sweep`` does);
- the overhead per chunk: a study of a function that does nothing, one point per chunk,
  on the same cluster (submission, scheduling, transfer, part file, combination);
- the CPU time of each (this process; or the client, the scheduler and the workers), which
  the load of a shared machine changes less than the wall-clock rates.
Flights: two_link and the gymnast (29 joints, every joint moving), 1 s of flight at
dt = 1 ms (1000 rk4 steps).  Medians of ``--repeats`` runs; the machine and versions are
recorded in BENCHMARKS.md (the section between the studies markers).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchfile import host, write_section  # noqa: E402
from generator import simulate as S  # noqa: E402
from generator import studies  # noqa: E402
from generator.build import c_sources  # noqa: E402
from generator.model import load_model  # noqa: E402
from generator.studies import flights as F  # noqa: E402
from generator.studies import cluster as C  # noqa: E402
from generator.studies import runner as R  # noqa: E402

BEGIN, END = "<!-- studies:begin -->", "<!-- studies:end -->"
FLIGHTS = {"two_link": 400, "gymnast": 200}
"""Flights per measurement."""
CHUNK = 50
EMPTY_CHUNKS = 200


def nothing(point):
    return {}


def machine() -> dict[str, str]:
    return {**host(("numpy", "dask", "distributed", "pyarrow")),
            "load": " ".join(f"{x:.1f}" for x in os.getloadavg())}



def motion_of(model, folder: Path):
    """1 s of every joint moving smoothly (101 samples), written as a motion file."""
    t = np.linspace(0.0, 1.0, 101)
    path = folder / f"{model.name}.csv"
    with open(path, "w") as f:
        f.write(",".join(["t", *model.coordinates]) + "\n")
        for x in t:
            q = [0.3 * np.sin(2 * np.pi * x + 0.4 * j) for j in range(model.nq)]
            f.write(",".join(repr(float(v)) for v in [x, *q]) + "\n")
    return S.read_motion(path, model)


def study_of(name: str, folder: Path):
    model = load_model(name)
    study = F.FlightStudy(model, motion_of(model, folder), c_sources(model), ("wz",), np.eye(4),
                          np.array([0.0, 5.0, 0.0, 0.0, 0.0, 4.9]), dt=1e-3)
    study.base_flight()
    return study, studies.make_grid(wz=(0.0, 3.0, FLIGHTS[name]))


def cpu_now(client) -> float:
    """CPU seconds used so far by this process, the scheduler and every worker (a LocalCluster's
    scheduler runs in this process: its time is this process's, counted once)."""
    workers = client.run(time.process_time)
    here = client.run_on_scheduler(os.getpid) == os.getpid()
    scheduler = 0.0 if here else client.run_on_scheduler(time.process_time)
    return time.process_time() + scheduler + sum(workers.values())


def measure(fn, repeats: int, client=None) -> tuple[float, float]:
    """Medians of (wall seconds, CPU seconds) of ``fn()``: this process's CPU, or with
    ``client`` that of the client, the scheduler and the workers together."""
    walls, cpus = [], []
    for _ in range(repeats):
        c0 = time.process_time() if client is None else cpu_now(client)
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append((time.process_time() if client is None else cpu_now(client)) - c0)
    return statistics.median(walls), statistics.median(cpus)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-write", action="store_true", help="print only, leave BENCHMARKS.md alone")
    args = ap.parse_args(argv)
    info = machine()
    rows = []
    with tempfile.TemporaryDirectory() as tmp, C.open_client(workers=2) as client:
        folder = Path(tmp)
        for name in FLIGHTS:
            study, design = study_of(name, folder)
            pts = design.points()
            wall1, cpu1 = measure(lambda: F.run_flights(study, 0, pts), args.repeats)
            run = lambda: R.run(F.run_flights, study, design, definition={"bench": time.time()},  # noqa: E731
                                parts=folder / "parts", chunk=CHUNK, client=client)
            run()      # the workers load the library once
            wall2, cpu2 = measure(run, args.repeats, client)
            n = design.size
            rows.append((name, study.model.nq, n, n / wall1, 1e3 * cpu1 / n, n / wall2, 1e3 * cpu2 / n))
            print(f"{name}: {n / wall1:.0f} flights/s in one process ({1e3 * cpu1 / n:.2f} ms CPU per flight),"
                  f" {n / wall2:.0f} flights/s on 2 workers ({1e3 * cpu2 / n:.2f} ms CPU per flight)")
        empty = studies.make_grid(x=(0.0, 1.0, EMPTY_CHUNKS))
        go = lambda: studies.run_study(nothing, empty, key=time.time(), chunk=1, client=client)  # noqa: E731
        go()
        wall, cpu = measure(go, args.repeats, client)
        per_chunk, cpu_chunk = wall / EMPTY_CHUNKS, cpu / EMPTY_CHUNKS
        print(f"overhead per chunk: {per_chunk * 1e3:.2f} ms of wall time, {cpu_chunk * 1e3:.2f} ms of CPU")
        load = " ".join(f"{x:.1f}" for x in os.getloadavg())

    lines = ["## Studies on Dask (`spacegen sweep`)", "",
             "Command: `.venv/bin/python benchmarks/bench_studies.py`", "",
             f"Run on {time.strftime('%Y-%m-%d')}: {info['cpu']}, {info['cores']} cores, {info['os']}; Python"
             f" {info['python']}, numpy {info['numpy']}, dask {info['dask']}, distributed {info['distributed']},"
             f" pyarrow {info['pyarrow']}. Medians of {args.repeats} runs. The machine is shared with other"
             f" jobs (load average {info['load']} at the start of the run, {load} at the end, on 2 cores), so"
             " the wall-clock rates are lower bounds; the CPU time per flight (this process, or the client, the"
             " scheduler and the workers together) does not depend on the load much.", "",
             f"Flights of 1 s at dt = 1 ms (1000 rk4 steps), every joint moving, the take-off somersault and"
             f" twist rates varied; on the cluster in chunks of {CHUNK} flights, results saved as part files"
             " and combined (what `spacegen sweep` does).", "",
             "| model | joints | flights | one process: flights/s | CPU per flight | LocalCluster of 2:"
             " flights/s | CPU per flight |",
             "|---|---|---|---|---|---|---|"]
    for name, nq, n, r1, c1, r2, c2 in rows:
        lines.append(f"| {name} | {nq} | {n} | {r1:.0f} | {c1:.2f} ms | {r2:.0f} | {c2:.2f} ms |")
    lines += ["", f"Overhead per chunk on the same cluster (a study of a function that does nothing, one point per"
                  f" chunk, {EMPTY_CHUNKS} chunks): **{per_chunk * 1e3:.1f} ms** of wall time,"
                  f" {cpu_chunk * 1e3:.1f} ms of CPU (client, scheduler and workers).", ""]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        write_section(BEGIN, END, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
