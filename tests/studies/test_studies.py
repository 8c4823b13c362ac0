"""Studies on Dask: ``spacegen sweep`` and ``generator.studies`` against serial flights
(``generator.simulate.simulate``), on a LocalCluster and on a ``dask scheduler`` with two
``dask worker`` processes; resuming, lost workers, bad input."""

import csv
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from generator import simulate as S
from generator import studies
from generator.build import c_sources
from generator.cli import main
from generator.errors import SpacegenError
from generator.model import load_model
from generator.rotations import trunk_angles
from generator.studies import cluster as C
from generator.studies import flights as F
from generator.studies import grid as G
from generator.studies import runner as R
from generator.studies.parts import saved_chunks

ROOT = Path(__file__).resolve().parents[2]
TESTS = Path(__file__).resolve().parent
TWIST = "0,0,2,0.1,0,1"


@pytest.fixture(scope="module")
def cache():
    """The build cache of the client and of the local workers (they share the user's); the
    dask workers of :func:`scheduler` have one of their own."""
    from generator.build import cache_dir
    return cache_dir()


@pytest.fixture(scope="module")
def client(cache):
    """A LocalCluster of 2 worker processes, shared by the tests of this module."""
    with C.open_client(workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory, cache):
    """A ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, with a build cache
    of their own (they compile the shipped C themselves); torn down at the end."""
    from distributed import Client

    d = tmp_path_factory.mktemp("dask")
    info = d / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(TESTS)]),
               SPACEGEN_CACHE=str(d / "worker-cache"))
    exe = Path(sys.executable).with_name("dask")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]
    log = open(d / "log.txt", "w")
    procs = [subprocess.Popen([*cmd, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)], env=env, stdout=log, stderr=log,
                              start_new_session=True)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert info.exists(), (d / "log.txt").read_text()
        for k in range(2):
            procs.append(subprocess.Popen([*cmd, "worker", "--scheduler-file", str(info), "--nthreads", "1",
                                           "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard",
                                           "--name", f"w{k}", "--local-directory", str(d)],
                                          env=env, stdout=log, stderr=log, start_new_session=True))
        c = Client(scheduler_file=str(info), timeout="60s")
        c.wait_for_workers(2, timeout=60)
        yield json.loads(info.read_text())["address"], c, d / "worker-cache"
        c.close()
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        log.close()


def write_motion(path, t, q, extra=None):
    cols = {"q1": q, **(extra or {})}
    with open(path, "w", newline="") as f:
        f.write(",".join(["t", *cols]) + "\n")
        for k in range(len(t)):
            f.write(",".join(repr(float(v)) for v in [t[k], *(c[k] for c in cols.values())]) + "\n")
    return path


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory):
    t = np.linspace(0.0, 0.5, 51)
    return write_motion(tmp_path_factory.mktemp("motion") / "m.csv", t, 0.8 * np.sin(4 * t) + 0.3 * t)


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def serial_row(model, motion, W01, p=None, dt=None, method="rk4"):
    """The final_* values of the flight flown alone, as simulate writes them (%.17g)."""
    traj = S.simulate(model, motion, dt=dt, method=method, W01=W01, p=p)
    angles = np.degrees(trunk_angles(traj.M01)[-1])
    values = [*traj.rows[-1], *angles, S.momentum_drift(traj)[-1]]
    names = ["final_" + c for c in S.COLUMNS] + ["final_somersault", "final_tilt", "final_twist",
                                                  "momentum_drift"]
    return {k: "%.17g" % v for k, v in zip(names, values)}


def check_rows_equal_serial(rows, model, motion, names, base=TWIST, dt=None):
    assert rows
    for row in rows:
        W01 = S.parse_twist(base)
        for name in names:
            W01[F.TWIST_NAMES.index(name)] = float(row[name])
        want = serial_row(model, motion, W01, dt=dt)
        got = {k: row[k] for k in want}
        assert got == want, row["flight"]
        assert row["error"] == ""


# ---------------------------------------------------------------- designs

def test_grid_is_the_product_of_the_ranges_last_name_fastest():
    d = studies.make_grid(a=(0.0, 1.0, 3), b=(-1.0, 1.0, 5), c=(2.0, 2.0, 1))
    want = list(itertools.product(np.linspace(0, 1, 3), np.linspace(-1, 1, 5), [2.0]))
    assert d.size == 15 and d.shape == (3, 5, 1)
    assert d.points().tolist() == [list(p) for p in want]
    assert np.array_equal(np.vstack([d.points(0, 4), d.points(4, 11), d.points(11, 99)]), d.points())


def test_sample_is_uniform_in_the_ranges_and_fixed_by_the_seed():
    d = studies.make_sample(2000, 7, x=(1.0, 3.0), y=(-5.0, -4.0))
    pts = d.points()
    assert pts.shape == (2000, 2)
    assert (pts[:, 0] >= 1).all() and (pts[:, 0] < 3).all() and (pts[:, 1] >= -5).all() and (pts[:, 1] < -4).all()
    assert abs(pts[:, 0].mean() - 2.0) < 0.05 and abs(pts[:, 1].std() - 1 / math.sqrt(12)) < 0.02
    assert np.array_equal(pts, studies.make_sample(2000, 7, x=(1.0, 3.0), y=(-5.0, -4.0)).points())
    assert not np.array_equal(pts, studies.make_sample(2000, 8, x=(1.0, 3.0), y=(-5.0, -4.0)).points())
    assert np.array_equal(d.points(10, 20), pts[10:20])


@pytest.mark.parametrize("text, message", [
    ("wx", "expected NAME=LO:HI:N"),
    ("=0:1:3", "expected NAME=LO:HI:N"),
    ("wx=0:1", "expected NAME=LO:HI:N, got 2 fields"),
    ("wx=a:1:3", "LO and HI must be numbers"),
    ("wx=0:inf:3", "must be finite"),
    ("wx=1:0:3", "LO (1) is larger than HI (0)"),
    ("wx=0:1:2.5", "N must be a whole number"),
    ("wx=0_1:1:3", "LO and HI must be numbers"),
    ("wx=0:１:3", "LO and HI must be numbers"),
    ("wx=0:1:1_0", "N must be a whole number"),
    ("wx=0:1:0", "N must be at least 1"),
    ("wx=0:1:1", "one value (N = 1) needs LO = HI"),
    ("wx=1:1:4", "use N = 1"),
])
def test_vary_text_errors(text, message):
    with pytest.raises(SpacegenError) as e:
        G.parse_vary(text)
    assert message in str(e.value) and str(e.value).startswith(f"--vary {text}")


# ---------------------------------------------------------------- command-line errors

@pytest.mark.parametrize("extra, message", [
    (["--vary", "motion_sped=0:1:3"], "unknown name 'motion_sped' (did you mean motion_speed?)"),
    (["--vary", "L=0:1:3"], "a model parameter (model 'two_link' has none)"),
    (["--vary", "wx=0:1:3", "--vary", "wx=0:2:3"], "--vary wx: given twice"),
    (["--vary", "wx=0:1:3", "--seed", "3"], "--seed: applies to --sample only"),
    (["--vary", "wx=0:1", "--sample", "0"], "--sample 0: must be from 1"),
    (["--vary", "motion_speed=0:1:3"], "motion_speed is a time factor"),
    (["--vary", "wz=0:20000:3"], "a take-off speed must be within"),
    (["--vary", "motion_delay=-1e300:1e300:2"], "motion_delay must be within +-1000 s"),
    ([], "a study needs at least one --vary"),
    (["--vary", "wx=0:1:3", "--chunk", "0"], "--chunk 0: at least 1"),
    (["--vary", "wx=0:1:3", "--workers", "0"], "--workers 0: at least 1"),
    (["--vary", "wx=0:1:3", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "give one"),
    (["--vary", "wx=0:1:3", "--plot", "p.png"], "--plot: name the result column"),
    (["--vary", "wx=0:1:3", "--plot-value", "final_twist"], "--plot-value: give the plot's file"),
    (["--vary", "wx=0:1:3", "--plot", "p.png", "--plot-value", "wx"], "--plot-value wx: not a result column"),
    (["--vary", "wx=0:1:2", "--vary", "wy=0:1:2", "--vary", "wz=0:1:2", "--plot", "p.png",
      "--plot-value", "final_twist"], "a plot shows one or two varied names, this study varies 3"),
    (["--vary", "wx=0:1:3", "--dt", "2"], "--dt 2 s is longer than the motion"),
    (["--vary", "wx=0:1:3", "--twist", "1,2"], "--twist: expected 6 comma-separated numbers"),
])
def test_bad_input_is_one_error_line_before_anything_runs(tmp_path, capsys, motion_file, cache, extra, message):
    out = tmp_path / "r.csv"
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--out", str(out), *extra])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [line for line in err.splitlines() if not line.startswith("spacegen: generating")]
    assert len(lines) == 1 and lines[0].startswith("spacegen: error: ") and message in lines[0], err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("extra, message", [
    (["--dt", "1_0e-3"], "argument --dt: '1_0e-3' is not a number"),
    (["--chunk", "١"], "argument --chunk: '١' is not a whole number"),
])
def test_number_options_are_plain_ascii(tmp_path, capsys, motion_file, extra, message):
    with pytest.raises(SystemExit) as ex:
        main(["sweep", "two_link", "--motion", str(motion_file), "--vary", "wx=0:1:3", "--out",
              str(tmp_path / "r.csv"), *extra])
    err = capsys.readouterr().err
    assert ex.value.code == 2 and err.startswith("spacegen: error: sweep: ") and message in err, err
    assert list(tmp_path.iterdir()) == []


def test_bad_output_and_unreachable_scheduler(tmp_path, capsys, motion_file, cache, monkeypatch):
    base = ["sweep", "two_link", "--motion", str(motion_file), "--vary", "wx=0:1:2"]
    assert main([*base, "--out", str(tmp_path / "r.txt")]) == 2
    assert "--out) must end with one of .csv, .parquet" in capsys.readouterr().err
    assert main([*base, "--out", str(motion_file)]) == 2
    assert "names the same file as the input --motion" in capsys.readouterr().err
    protected = tmp_path / "old.csv"
    protected.write_text("an older result\n")
    protected.chmod(0o444)
    assert main([*base, "--out", str(protected)]) == 2
    err = capsys.readouterr().err
    assert f"spacegen: error: {protected}: is write-protected" in err and "swept" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.csv"]
    monkeypatch.setenv("SPACEGEN_CONNECT_TIMEOUT", "1s")
    assert main([*base, "--out", str(tmp_path / "r.csv"), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "spacegen: error: --scheduler tcp://127.0.0.1:1: cannot connect" in err and "Traceback" not in err
    assert not (tmp_path / "r.csv").exists()


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:1", "notanaddress"])
def test_a_scheduler_that_cannot_be_reached_leaves_nothing_behind(tmp_path, capsys, motion_file, cache, monkeypatch,
                                                                  address):
    monkeypatch.setenv("SPACEGEN_CONNECT_TIMEOUT", "1s")
    (tmp_path / "rs.csv").write_text("an older result\n")
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--vary", "wx=0:1:2",
               "--out", str(tmp_path / "rs.csv"),
               "--scheduler", address])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [line for line in err.splitlines() if not line.startswith("spacegen: generating")]
    assert len(lines) == 1 and lines[0].startswith(f"spacegen: error: --scheduler {address}: cannot connect"), err
    assert [p.name for p in tmp_path.iterdir()] == ["rs.csv"]
    assert (tmp_path / "rs.csv").read_text() == "an older result\n"


def _interrupted(*args, **kwargs):
    raise KeyboardInterrupt


def test_ctrl_c_before_any_chunk_is_saved_leaves_nothing_behind(tmp_path, capsys, motion_file, cache, monkeypatch):
    monkeypatch.setattr(R, "open_client", _interrupted)     # the name runner.run calls
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--vary", "wx=0:1:2",
               "--out", str(tmp_path / "r.csv"),
               "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 130, err
    lines = [line for line in err.splitlines() if not line.startswith("spacegen: generating")]
    assert lines == ["spacegen: interrupted before any chunk was saved (nothing was written)"], err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- sweeps equal serial flights

def test_sweep_with_workers_equals_serial_flights_and_simulate(tmp_path, capsys, motion_file, cache):
    """The command as a user runs it (its own LocalCluster of 2): every row is the flight flown
    alone; one row is also byte for byte the last row of 'spacegen simulate --out'."""
    out = tmp_path / "r.csv"
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--twist", TWIST, "--vary", "wz=-1:2:3",
               "--vary", "vx=0:0.3:2", "--out", str(out), "--workers", "2", "--chunk", "2"])
    text = capsys.readouterr()
    assert rc == 0, text.err
    assert "swept 6 flights of two_link (3 x 2 grid of wz, vx)" in text.out and "3 of 3 chunks computed" in text.out
    rows = read_csv(out)
    assert [(float(r["wz"]), float(r["vx"])) for r in rows] == list(itertools.product([-1, 0.5, 2], [0, 0.3]))
    model = load_model("two_link")
    check_rows_equal_serial(rows, model, S.read_motion(motion_file, model), ("wz", "vx"))
    assert not list(tmp_path.glob("*.parts-*"))
    row = rows[3]
    rc = main(["simulate", "two_link", "--motion", str(motion_file), "--twist", f"0,0,{row['wz']},{row['vx']},0,1",
               "--out", str(tmp_path / "t.csv")])
    assert rc == 0
    last = read_csv(tmp_path / "t.csv")[-1]
    assert {k: row["final_" + k] for k in last} == last


@pytest.mark.slow
def test_parquet_holds_the_same_values_as_csv(tmp_path, motion_file, client):
    model = load_model("two_link")
    motion = S.read_motion(motion_file, model)
    study = F.FlightStudy(model, motion, c_sources(model), ("wy",), np.eye(4), S.parse_twist(TWIST))
    design = studies.make_grid(wy=(0.0, 1.0, 3))
    a = R.run(F.run_flights, study, design, definition=study.definition(), out=tmp_path / "r.parquet", client=client)
    R.run(F.run_flights, study, design, definition=study.definition(), out=tmp_path / "r.csv", client=client)
    table = pq.read_table(tmp_path / "r.parquet")
    assert table.equals(a.table) and table.column_names == list(study.columns())
    for row, crow in zip(table.to_pylist(), read_csv(tmp_path / "r.csv")):
        for k, v in row.items():
            assert (crow[k] == v) if isinstance(v, str) else float(crow[k]) == v or (math.isnan(v) and crow[k] == "nan")


PARAMETRIC = """
name = "arm_p"
[parameters]
L = 0.3
m2 = 2.0
[[body]]
name = "trunk"
mass = 10.0
com = [0.0, 0.02, 0.0]
inertia = [1.0, 1.2, 0.9, 0.01, 0.0, 0.0]
[[body]]
name = "arm"
parent = "trunk"
xyz = [0.1, 0.0, "L"]
joints = [{ name = "q1", type = "revolute", axis = "x" }]
mass = "m2"
com = [0.0, 0.0, -0.25]
inertia = [0.08, 0.07, 0.01, 0.0, 0.0, 0.0]
"""


def test_model_parameters_are_varied_in_p(tmp_path, client, motion_file):
    """A parameter of [parameters] by name: each flight is the serial flight with that p."""
    (tmp_path / "arm_p.toml").write_text(PARAMETRIC)
    model = load_model(tmp_path / "arm_p.toml")
    motion = S.read_motion(motion_file, model)
    W01 = np.array([0.5, 1.0, -0.3, 0, 0, 1])
    files = c_sources(model)
    study = F.FlightStudy(model, motion, files, ("L", "m2"), np.eye(4), W01)
    design = studies.make_grid(L=(0.1, 0.5, 2), m2=(1.0, 3.0, 2))
    rows = R.run(F.run_flights, study, design, definition=study.definition(), client=client).table.to_pylist()
    assert len(rows) == 4
    for row in rows:
        traj = S.simulate(model, motion, W01=W01, p=[row["L"], row["m2"]], files=files)
        assert [row["final_" + c] for c in S.COLUMNS] == traj.rows[-1].tolist()
    assert len({row["final_hx"] for row in rows}) == 4     # p changes the flight


def test_a_point_whose_parameters_break_the_model_is_not_flown(tmp_path, motion_file, cache):
    """A swept parameter value is held to the model file's rules: m2 <= 0 is not flown (NaN
    and the rule in error); the valid point is the serial flight."""
    (tmp_path / "arm_p.toml").write_text(PARAMETRIC)
    model = load_model(tmp_path / "arm_p.toml")
    motion = S.read_motion(motion_file, model)
    files = c_sources(model)
    study = F.FlightStudy(model, motion, files, ("m2",), np.eye(4), np.zeros(6))
    rows = F.run_flights(study, 0, np.array([[-2.0], [0.0], [3.0]])).to_pylist()
    for row, m2 in zip(rows[:2], ("-2.0", "0.0")):
        assert row["error"] == f"body 'arm', field 'mass': must be positive, got {m2} (parameter m2 = {m2})", row
        assert all(math.isnan(row["final_" + c]) for c in S.COLUMNS)
    traj = S.simulate(model, motion, W01=np.zeros(6), p=[0.3, 3.0], files=files)
    assert rows[2]["error"] == "" and [rows[2]["final_" + c] for c in S.COLUMNS] == traj.rows[-1].tolist()


def test_a_plot_that_fails_leaves_the_old_results(tmp_path, capsys, motion_file, client, cache, monkeypatch):
    """--out and --plot are one set: a plot that cannot be drawn after the flights leaves the
    old --out file as it was (the chunks stay saved for the next run)."""
    from generator.studies import plot as P

    def fails(*args, **kwargs):
        raise SpacegenError("p.png: cannot draw the plot (a test)")

    monkeypatch.setattr(P, "render_study", fails)
    out = tmp_path / "r.csv"
    out.write_text("an older result\n")
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--vary", "wz=0:1:2",
               "--scheduler", client.scheduler.address, "--out", str(out), "--plot", str(tmp_path / "p.png"),
               "--plot-value", "final_twist"])
    err = capsys.readouterr().err
    assert rc == 2 and "spacegen: error: p.png: cannot draw the plot (a test)" in err, err
    assert out.read_text() == "an older result\n" and not (tmp_path / "p.png").exists()
    (parts,) = [p for p in tmp_path.iterdir() if p.name.startswith("r.csv.parts-")]
    assert saved_chunks(parts) == 2


def _cubic_motion(path, t, c, t0=0.0):
    """q = 0.2 + c (t - t0)^3 with its rates (0 before t0): a C2 motion the splines reproduce."""
    s = np.maximum(t - t0, 0.0)
    return write_motion(path, t, 0.2 + c * s ** 3, {"q1_d": 3 * c * s ** 2, "q1_dd": 6 * c * s})


@pytest.mark.parametrize("name, value, reference", [
    ("motion_scale", 0.5, lambda t: (t, 0.5 * 4.0, 0.0)),
    ("motion_speed", 0.8, lambda t: (t, 4.0 * 0.8 ** 3, 0.0)),
    ("motion_delay", 0.2, lambda t: (t, 4.0, 0.2)),
])
def test_motion_transforms_equal_the_transformed_motion_file(tmp_path, client, name, value, reference):
    """q = 0.2 + 4 t^3 scaled (about q(0)), slowed down or delayed (held at rest before, as it
    starts at rest) is again a cubic, written as a motion file of its own and flown alone."""
    model = load_model("two_link")
    t = np.linspace(0.0, 0.6, 61)
    motion = S.read_motion(_cubic_motion(tmp_path / "m.csv", t, 4.0), model)
    tt, c, t0 = reference(t)
    ref = S.read_motion(_cubic_motion(tmp_path / "ref.csv", tt, c, t0), model)
    W01 = S.parse_twist("0.3,0.2,2,0,0,1")
    study = F.FlightStudy(model, motion, c_sources(model), (name,), np.eye(4), W01)
    ident = F.IDENTITY[name]
    design = studies.make_grid(**{name: (min(ident, value), max(ident, value), 2)})
    rows = R.run(F.run_flights, study, design, definition=study.definition(), client=client).table.to_pylist()
    by = {row[name]: row for row in rows}
    same = S.simulate(model, motion, W01=W01).rows[-1]
    assert [by[ident]["final_" + k] for k in S.COLUMNS] == same.tolist()       # the identity: exact
    want = S.simulate(model, ref, W01=W01).rows[-1]
    got = np.array([by[value]["final_" + k] for k in S.COLUMNS])
    assert np.abs(got - want).max() < 1e-9, np.abs(got - want).max()
    assert np.abs(got - same).max() > 1e-3


def test_a_flight_that_fails_gets_nan_and_its_reason(tmp_path, client, motion_file):
    model = load_model("two_link")
    motion = S.read_motion(motion_file, model)
    study = F.FlightStudy(model, motion, c_sources(model), ("wz",), np.eye(4), np.zeros(6), method="taylor2",
                          dt=0.05)
    rows = R.run(F.run_flights, study, studies.make_grid(wz=(0.0, 200.0, 2)), definition=study.definition(),
                 client=client).table.to_pylist()
    assert rows[0]["error"] == "" and np.isfinite(rows[0]["final_M00"])
    assert "no longer a rotation" in rows[1]["error"] and math.isnan(rows[1]["final_M00"])


def test_the_error_column_gives_the_flight_s_reason_without_simulate_s_ending(motion_file, cache):
    """simulate's refusal ends with "(nothing was written)", about its --out: not in a sweep's row."""
    model = load_model("two_link")
    motion = S.read_motion(motion_file, model)
    files = c_sources(model)
    taylor2 = F.FlightStudy(model, motion, files, ("wz",), np.eye(4), np.zeros(6), method="taylor2", dt=0.05)
    rk4 = F.FlightStudy(model, motion, files, ("wx", "wy", "wz"), np.eye(4), np.zeros(6))
    with pytest.raises(SpacegenError, match=r"use a smaller --dt \(nothing was written\)$"):
        taylor2.flight([200.0])
    (turned,) = F.run_flights(taylor2, 0, np.array([[200.0]])).column("error").to_pylist()
    (diverged,) = F.run_flights(rk4, 0, np.array([[1e4, 1e4, 1e4]])).column("error").to_pylist()
    assert turned.startswith("taylor2: the trunk pose is no longer a rotation from step") and turned.endswith(
        "use a smaller --dt"), turned
    assert diverged.startswith("the simulation diverged") and diverged.endswith("the motion and --dt"), diverged


# ---------------------------------------------------------------- resuming and lost workers

class Logged:
    """y = a^2 - b, each point computed appended to ``log`` (one line per point)."""

    def __init__(self, log):
        self.log = str(log)

    def __call__(self, point):
        with open(self.log, "a") as f:
            f.write(f"{point['a']!r} {point['b']!r}\n")
        return {"y": point["a"] ** 2 - point["b"], "big": point["a"] > 0.5}


def test_an_interrupted_study_resumes_without_recomputing_finished_chunks(tmp_path, client):
    design = studies.make_grid(a=(0.0, 1.0, 6), b=(0.0, 2.0, 3))        # 18 points, 9 chunks of 2
    out = tmp_path / "t.csv"
    saved = []

    def stop(i, rows):
        saved.append(i)
        if len(saved) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        studies.run_study(Logged(tmp_path / "log1"), design, out=out, chunk=2, client=client, on_chunk=stop)
    assert not out.exists()
    (parts,) = tmp_path.glob("t.csv.parts-*")
    assert sorted(int(p.stem[6:]) for p in parts.glob("chunk-*.parquet")) == sorted(saved)
    stats = {p.name: p.stat().st_mtime_ns for p in parts.glob("chunk-*")}

    kept = {}
    res = studies.run_study(Logged(tmp_path / "log2"), design, out=out, chunk=2, client=client,
                            on_chunk=lambda i, rows: kept.update({p.name: p.stat().st_mtime_ns
                                                                  for p in parts.glob("chunk-*") if p.name in stats}))
    assert kept == stats                                  # the saved parts were not written again
    assert sorted(res.computed) == sorted(set(range(9)) - set(saved)) and res.reused == 3
    pts = design.points()
    again = {tuple(map(float, line.split())) for line in (tmp_path / "log2").read_text().splitlines()}
    want = {tuple(pts[k]) for i in res.computed for k in (2 * i, 2 * i + 1)}
    assert again == want                                  # the second run computed those points only
    rows = read_csv(out)
    assert [float(r["y"]) for r in rows] == [a * a - b for a, b in pts]
    assert [r["big"] for r in rows] == ["true" if a > 0.5 else "false" for a, _ in pts]
    assert not parts.exists()


class FailsOnceMarked:
    """y = a, or a ValueError for every point once ``marker`` exists."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __call__(self, point):
        if os.path.exists(self.marker):
            raise ValueError("no flight today")
        return {"y": point["a"]}


def test_a_run_that_saves_no_chunk_removes_the_part_folder_it_made_and_no_other(tmp_path, client):
    design = studies.make_grid(a=(0.0, 1.0, 4))                        # 4 chunks of 1
    work = tmp_path / "work"
    work.mkdir()
    marker = tmp_path / "fail"
    fn = FailsOnceMarked(marker)
    marker.touch()
    failed = r"chunk \d failed on a worker \(ValueError: no flight today\); no chunk was finished in this run"
    with pytest.raises(SpacegenError, match=failed):
        studies.run_study(fn, design, out=work / "t.csv", chunk=1, client=client)
    with pytest.raises(SpacegenError, match=failed):
        studies.run_study(fn, design, parts=work / "parts" / "of" / "t", chunk=1, client=client)
    assert list(work.iterdir()) == []

    marker.unlink()
    with pytest.raises(KeyboardInterrupt):
        studies.run_study(fn, design, out=work / "t.csv", chunk=1, client=client, on_chunk=_interrupted)
    (parts,) = work.glob("t.csv.parts-*")
    kept = {p.name: p.read_bytes() for p in parts.iterdir()}
    assert "study.json" in kept and len(kept) >= 2
    marker.touch()
    with pytest.raises(SpacegenError, match=failed):
        studies.run_study(fn, design, out=work / "t.csv", chunk=1, client=client)
    assert {p.name: p.read_bytes() for p in parts.iterdir()} == kept
    assert [p.name for p in work.iterdir()] == [parts.name]


class Slow(Logged):
    """:class:`Logged`, 0.2 s a point."""

    def __call__(self, point):
        time.sleep(0.2)
        return super().__call__(point)


class Stop(Exception):
    pass


def test_a_run_interrupted_beside_another_of_the_same_study_leaves_that_one_alone(tmp_path, client):
    """Two runs of one study on one scheduler (two users, or a resume started while the
    interrupted run's tasks are still being cancelled) do not share tasks: the run that
    stops cancels its own, and the other finishes with every point computed by itself."""
    design = studies.make_grid(a=(0.0, 1.0, 6), b=(0.0, 2.0, 4))        # 24 points, 12 chunks of 2
    results, started = {}, threading.Event()

    def other():
        try:
            results["other"] = studies.run_study(Slow(tmp_path / "log-other"), design, out=tmp_path / "other.csv",
                                                 chunk=2, client=client, on_chunk=lambda i, rows: started.set())
        except Exception as err:
            results["error"] = err
            started.set()

    def stop(i, rows):
        raise Stop

    thread = threading.Thread(target=other)
    thread.start()
    try:
        assert started.wait(60)                   # the other run is under way, with chunks still to come
        with pytest.raises(Stop):
            studies.run_study(Slow(tmp_path / "log-stop"), design, out=tmp_path / "stop.csv", chunk=2,
                              client=client, on_chunk=stop)
    finally:
        thread.join(120)
    assert "other" in results, results.get("error")
    assert sorted(results["other"].computed) == list(range(12))
    rows = read_csv(tmp_path / "other.csv")
    assert [float(r["y"]) for r in rows] == [a * a - b for a, b in design.points()]
    assert len((tmp_path / "log-other").read_text().splitlines()) == 24


@pytest.mark.slow
def test_ctrl_c_on_the_command_then_the_same_command_finishes(tmp_path, motion_file, client, cache):
    """A real SIGINT to 'spacegen sweep': it says what is saved; the same command computes the rest.
    The command starts with SIGINT's default action even where the tests run as a background
    job (which ignores SIGINT, and a child inherits that): an ignored SIGINT is the user's
    choice, which spacegen keeps, as POSIX programs do."""
    cmd = [sys.executable, "-m", "generator.cli", "sweep", "two_link", "--motion", str(motion_file),
           "--twist", TWIST, "--vary", "wz=0:2:12", "--dt", "2e-5", "--chunk", "1", "--out", "r.csv",
           "--scheduler", client.scheduler.address]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)   # a handler: the default after exec
    try:
        proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, inherited)
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob("r.csv.parts-*/chunk-*.parquet")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    (parts,) = tmp_path.glob("r.csv.parts-*")
    saved = len(list(parts.glob("chunk-*.parquet")))
    assert f"spacegen: interrupted: {saved} of 12 chunks are saved in" in err and saved < 12
    res = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"{12 - saved} of 12 chunks computed ({12 - saved} flights), {saved} reused" in res.stdout
    model = load_model("two_link")
    rows = read_csv(tmp_path / "r.csv")
    assert len(rows) == 12
    check_rows_equal_serial(rows[::5], model, S.read_motion(motion_file, model), ("wz",), dt=2e-5)


def test_ctrl_c_on_the_terminal_stops_a_local_cluster_with_one_clean_line(tmp_path, motion_file, cache):
    """SIGINT to the whole process group, as a terminal's Ctrl-C sends it: the worker
    processes of the command's LocalCluster get it too, and neither they nor the scheduler
    may print anything (a worker's KeyboardInterrupt traceback, a worker 'lost' with its
    scattered data) beside the command's own line."""
    cmd = [sys.executable, "-m", "generator.cli", "sweep", "two_link", "--motion", str(motion_file),
           "--twist", TWIST, "--vary", "wz=0:2:40", "--dt", "2e-5", "--chunk", "1", "--out", "r.csv",
           "--workers", "1"]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
    finally:
        signal.signal(signal.SIGINT, inherited)
    try:
        deadline = time.monotonic() + 60
        while not list(tmp_path.glob("r.csv.parts-*/chunk-*.parquet")) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    (parts,) = tmp_path.glob("r.csv.parts-*")
    saved = len(list(parts.glob("chunk-*.parquet")))
    lines = [line for line in err.splitlines() if not line.startswith("spacegen: generating")]
    assert lines == [(f"spacegen: interrupted: {saved} of 40 chunks are saved in {parts.name}; run the same"
                      " command again to compute the others")], err
    assert 1 <= saved < 40


# ---------------------------------------------------------------- a real scheduler

@pytest.mark.slow
def test_sweep_on_a_dask_scheduler_equals_serial_flights(tmp_path, capsys, motion_file, scheduler):
    """'spacegen sweep --scheduler' against 'dask scheduler' + 2 'dask worker': the rows are the
    serial flights; the workers built the library in their own cache from the shipped C."""
    address, _, worker_cache = scheduler
    out = tmp_path / "r.parquet"
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--twist", TWIST, "--vary", "wx=0:1:2",
               "--vary", "wz=0:3:3", "--out", str(out), "--scheduler", address, "--chunk", "2"])
    assert rc == 0, capsys.readouterr().err
    rows = [{k: ("%.17g" % v if isinstance(v, float) else v) for k, v in r.items()}
            for r in pq.read_table(out).to_pylist()]
    assert len(rows) == 6
    model = load_model("two_link")
    check_rows_equal_serial(rows, model, S.read_motion(motion_file, model), ("wx", "wz"))
    assert list(worker_cache.glob("*/lib.so"))


class KillsItsWorker:
    """y = 3a + 1; the first time it meets a = 0.5 it kills its own worker process (SIGKILL)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __call__(self, point):
        if point["a"] == 0.5 and not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os.kill(os.getpid(), signal.SIGKILL)
        return {"y": 3 * point["a"] + 1}


@pytest.mark.slow
def test_a_chunk_whose_worker_dies_is_run_again_on_a_real_scheduler(tmp_path, scheduler):
    address, c, _ = scheduler
    design = studies.make_grid(a=(0.0, 1.0, 9))
    res = studies.run_study(KillsItsWorker(tmp_path / "killed"), design, chunk=3, scheduler=address)
    assert (tmp_path / "killed").exists()
    assert [r["y"] for r in res.table.to_pylist()] == [3 * a + 1 for a in np.linspace(0, 1, 9)]


# ---------------------------------------------------------------- plots

def test_plots_of_a_grid(tmp_path, capsys, motion_file, client, cache):
    from PIL import Image

    from generator.studies import plot as P

    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--twist", TWIST, "--scheduler",
               client.scheduler.address, "--vary", "wz=0:2:3", "--vary", "wy=0:1:2", "--out", str(tmp_path / "a.csv"),
               "--plot", str(tmp_path / "heat.png"), "--plot-value", "final_twist"])
    assert rc == 0, capsys.readouterr().err
    with Image.open(tmp_path / "heat.png") as im:
        assert im.size == (840, 600)
    design = studies.make_grid(wz=(0.0, 2.0, 4))
    table = pa.table({"wz": design.points()[:, 0], "final_hz": [1.0, 2.0, float("nan"), 4.0]})
    P.plot_study(table, design, "final_hz", tmp_path / "line.svg")
    assert "<svg" in (tmp_path / "line.svg").read_text()[:1000]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "heat.png", "line.svg"]


# ---------------------------------------------------------------- last: it kills a worker of the cluster

@pytest.mark.slow
def test_a_worker_killed_mid_sweep_still_gives_every_flight(tmp_path, client, motion_file):
    """A LocalCluster worker SIGKILLs itself in the middle of its chunk (the first time the
    chunk runs): Dask runs the chunk again on a worker that lives, and every flight is there."""
    model = load_model("two_link")
    motion = S.read_motion(motion_file, model)
    study = F.FlightStudy(model, motion, c_sources(model), ("wz",), np.eye(4), S.parse_twist(TWIST), dt=2e-5)
    marker = str(tmp_path / "killed")

    def dies_once(shared, start, values):
        rows = F.run_flights(shared, start, values[:1])      # some work done, then the process dies
        if start == 2 and not os.path.exists(marker):
            open(marker, "w").close()
            os.kill(os.getpid(), signal.SIGKILL)
        return F.run_flights(shared, start, values) if len(values) > 1 else rows

    design = studies.make_grid(wz=(0.0, 2.0, 8))
    res = R.run(dies_once, study, design, definition=study.definition(), chunk=2, client=client)
    assert os.path.exists(marker), "no worker was killed"
    assert sorted(res.computed) == list(range(4))
    rows = res.table.to_pylist()
    assert [r["flight"] for r in rows] == list(range(8))
    for r in rows[::3]:
        traj = S.simulate(model, motion, dt=2e-5, W01=[0, 0, r["wz"], 0.1, 0, 1])
        assert [r["final_" + c] for c in S.COLUMNS] == traj.rows[-1].tolist()


@pytest.mark.slow
def test_the_ocp_multistart_example_equals_serial_solves(tmp_path):
    """examples/ocp_multistart.py (2 starts of a coarse grid, 3 IPOPT iterations): each row is
    the solve of its initial guess run here alone."""
    res = subprocess.run([sys.executable, str(ROOT / "examples" / "ocp_multistart.py"), "--starts", "2",
                          "--intervals", "6", "--max-iter", "3", "--workers", "1", "--out", "starts.csv"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert res.returncode in (0, 1) and "Traceback" not in res.stderr, res.stderr
    assert "2 starts (seed 1)" in res.stdout and "wrote starts.csv" in res.stdout
    rows = read_csv(tmp_path / "starts.csv")
    assert [r["point"] for r in rows] == ["0", "1"]
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import twisting_somersault as ts
    finally:
        sys.path.remove(str(ROOT / "examples"))
    m = ts.load_module(str(ROOT / "generated" / "gymnast"), "gymnast_casadi")
    Fr, _, _ = ts.interval_map(m, 6, 1.0)
    for r in rows:
        point = {k: float(r[k]) for k in ("rate", "twist", "dip_l", "dip_r")}
        sol = ts.solve(Fr, 6, 1.0, guess=ts.initial_guess(6, 1.0, **point), max_iter=3)
        assert int(r["iterations"]) == sol.iterations and r["status"] == sol.status
        assert float(r["objective"]) == pytest.approx(sol.objective, rel=1e-9)
        assert float(r["final_twist"]) == pytest.approx(sol.angles[-1, 2], rel=1e-9, abs=1e-9)


def test_the_sync_cancel_noise_after_a_ctrl_c_is_dropped_and_nothing_else():
    """tornado logs "Exception in callback %r" with the callback as its argument; only the one
    of distributed's sync() cancel (scheduled by a Ctrl-C) is dropped."""
    import functools
    import logging

    from distributed.utils import sync

    def record(callback):
        return logging.LogRecord("tornado.application", logging.ERROR, __file__, 1, "Exception in callback %r",
                                 (callback,), None)

    def cancel():
        pass
    cancel.__qualname__ = "sync.<locals>.cancel"       # as distributed.utils.sync's own
    assert sync.__qualname__ == "sync"
    assert not C.SYNC_CANCEL_NOISE.filter(record(functools.partial(cancel)))
    assert C.SYNC_CANCEL_NOISE.filter(record(functools.partial(print)))
    assert C.SYNC_CANCEL_NOISE.filter(logging.LogRecord("x", logging.ERROR, __file__, 1, "no args", None, None))
    with C.open_client(workers=1):
        assert C.SYNC_CANCEL_NOISE in logging.getLogger("tornado.application").filters
