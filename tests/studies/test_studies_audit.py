"""Audit of ``spacegen sweep`` and ``generator.studies``: damaged part files, names that clash
with the result columns, ranges beyond a double, the take-off values --vary replaces, the
points of a long axis, warnings before errors."""

import csv
import math
import struct
import tracemalloc

import numpy as np
import pyarrow.parquet as pq
import pytest

from generator import simulate as S
from generator import studies
from generator.cli import main
from generator.errors import SpacegenError
from generator.model import load_model
from generator.rotations import trunk_angles
from generator.studies import cluster as C
from generator.studies import grid as G
from generator.studies.parts import combine


@pytest.fixture(scope="module")
def client():
    with C.open_client(workers=1) as c:
        yield c


@pytest.fixture(scope="module")
def motion_file(tmp_path_factory):
    t = np.linspace(0.0, 0.5, 51)
    q = 0.8 * np.sin(4 * t) + 0.3 * t
    path = tmp_path_factory.mktemp("motion") / "m.csv"
    path.write_text("t,q1\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, q)))
    return path


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def wavy(point):
    """Incompressible values (a part file holds their bytes as they are)."""
    return {"y": math.sin(7.0 * point["a"] + 1.0) / 3.0}


def _study(tmp_path, client):
    design = studies.make_grid(a=(0.0, 1.0, 6))
    first = studies.run_study(wavy, design, parts=tmp_path / "parts", chunk=2, client=client)
    assert sorted(first.computed) == [0, 1, 2]
    return design, first.parts


def _check_table(table, design):
    assert table.column("point").to_pylist() == list(range(design.size))
    assert table.column("y").to_pylist() == [math.sin(7.0 * a + 1.0) / 3.0 for (a,) in design.points()]


def test_a_part_whose_pages_cannot_be_read_is_computed_again(tmp_path, client):
    """The footer of chunk 1 is intact (its metadata reads), the first page header is not."""
    design, parts = _study(tmp_path, client)
    part = parts / "chunk-000001.parquet"
    data = bytearray(part.read_bytes())
    data[4:12] = b"\xff" * 8
    part.write_bytes(bytes(data))
    assert pq.read_metadata(part).num_rows == 2
    again = studies.run_study(wavy, design, parts=tmp_path / "parts", chunk=2, client=client)
    assert again.computed == [1] and again.reused == 2
    _check_table(again.table, design)


def test_a_part_with_a_flipped_bit_is_computed_again(tmp_path, client):
    """A value's bytes changed in place (in its page and in the statistics): the file still
    reads, with another number."""
    design, parts = _study(tmp_path, client)
    part = parts / "chunk-000001.parquet"
    data = bytearray(part.read_bytes())
    value = struct.pack("<d", math.sin(7.0 * design.points(3, 4)[0, 0] + 1.0) / 3.0)
    at = [k for k in range(len(data)) if data.startswith(value, k)]
    assert at
    for k in at:
        data[k] ^= 1
    part.write_bytes(bytes(data))
    again = studies.run_study(wavy, design, parts=tmp_path / "parts", chunk=2, client=client)
    assert again.computed == [1] and again.reused == 2
    _check_table(again.table, design)


COLUMN_PARAMETER = """
name = "arm_c"
[parameters]
{name} = 2.0
[[body]]
name = "trunk"
mass = 10.0
com = [0.0, 0.02, 0.0]
inertia = [1.0, 1.2, 0.9, 0.01, 0.0, 0.0]
[[body]]
name = "arm"
parent = "trunk"
xyz = [0.1, 0.0, 0.3]
joints = [{{ name = "q1", type = "revolute", axis = "x" }}]
mass = "{name}"
com = [0.0, 0.0, -0.25]
inertia = [0.08, 0.07, 0.01, 0.0, 0.0, 0.0]
"""


@pytest.mark.parametrize("name", ["flight", "final_t", "final_hz", "momentum_drift", "error"])
def test_a_parameter_named_as_a_result_column_is_refused(tmp_path, capsys, motion_file, name):
    """Its column and the result's would be one: the flight index or the varied values were lost."""
    model = tmp_path / "arm_c.toml"
    model.write_text(COLUMN_PARAMETER.format(name=name))
    out = tmp_path / "r.csv"
    rc = main(["sweep", str(model), "--motion", str(motion_file), "--vary", f"{name}=1:3:2", "--out", str(out),
               "--workers", "1"])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if not line.startswith("spacegen: generating")]
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"spacegen: error: --vary {name}=1:3:2: ") and "result column" in lines[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm_c.toml"]


def test_a_varied_name_point_is_refused_by_run_study(tmp_path):
    with pytest.raises(SpacegenError, match="point"):
        studies.run_study(wavy, studies.make_grid(point=(0.0, 1.0, 2)), out=tmp_path / "t.csv")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("make", [
    lambda: G.parse_vary("L=-1.7e308:1.7e308:3"),
    lambda: G.parse_vary("L=-1e308:1e308", sample=True),
    lambda: studies.make_grid(L=(-1e308, 1e308, 3)),
    lambda: studies.make_sample(3, 0, L=(-1e308, 1e308)),
])
def test_a_range_wider_than_a_double_is_refused(make):
    """Both ends are finite but HI - LO is not: the points were NaN and inf."""
    with pytest.raises(SpacegenError, match="HI - LO"):
        make()


def test_make_grid_refuses_ranges_that_are_not_finite():
    for lo, hi in ((0.0, math.inf), (math.nan, 1.0)):
        with pytest.raises(SpacegenError, match="must be finite"):
            studies.make_grid(a=(lo, hi, 3))
    assert studies.make_grid(a=(1.0, 0.0, 3)).points()[:, 0].tolist() == [1.0, 0.5, 0.0]


def test_the_twist_components_that_vary_replaces_do_not_refuse_the_sweep(tmp_path, capsys, motion_file, client):
    """--twist's wz = 200 turns taylor2's pose off a rotation at dt = 0.05, but every flight has wz from
    --vary: each row is the flight flown alone."""
    out = tmp_path / "r.csv"
    twist = "0.1,0,200,0,0,1"
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--twist", twist, "--method", "taylor2",
               "--dt", "0.05", "--vary", "wz=0:1:2", "--out", str(out), "--scheduler", client.scheduler.address])
    err = capsys.readouterr().err
    assert rc == 0, err
    model = load_model("two_link")
    motion = S.read_motion(motion_file, model)
    rows = read_csv(out)
    assert [float(r["wz"]) for r in rows] == [0.0, 1.0]
    for row in rows:
        W01 = S.parse_twist(twist)
        W01[2] = float(row["wz"])
        traj = S.simulate(model, motion, dt=0.05, method="taylor2", W01=W01)
        assert [float(row["final_" + c]) for c in S.COLUMNS] == traj.rows[-1].tolist()
        assert float(row["final_twist"]) == np.degrees(trunk_angles(traj.M01)[-1])[2]
        assert row["error"] == ""


def test_a_dt_longer_than_the_motion_is_still_refused_before_anything_runs(tmp_path, capsys, motion_file):
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--vary", "wz=0:1:2", "--dt", "2",
               "--out", str(tmp_path / "r.csv"), "--workers", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "--dt 2 s is longer than the motion" in err, err
    assert list(tmp_path.iterdir()) == []


def test_the_chunks_of_a_long_axis_do_not_each_make_the_whole_axis():
    """A 1-D grid of 5e6 points: the points of one chunk of 1000 (8 kB) once cost the
    linspace of the whole axis (40 MB), for each of its 5000 chunks."""
    n = 5 * 10 ** 6
    starts = (0, 2_000_000, n - 1000)
    d = studies.make_grid(a=(-1.0, 3.0, n))
    d.points(0, 1000)
    tracemalloc.start()
    try:
        chunks = [d.points(k, k + 1000) for k in starts]
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 10 ** 6, peak
    axis = np.linspace(-1.0, 3.0, n)
    for k, c in zip(starts, chunks):
        assert np.array_equal(c[:, 0], axis[k:k + 1000])


def test_a_sample_with_a_bad_vary_gives_the_error_line_only(tmp_path, capsys, motion_file):
    """The "N is not used" warnings came first, for a command that then stops on bad input."""
    rc = main(["sweep", "two_link", "--motion", str(motion_file), "--vary", "wx=0:1:3", "--vary", "wx=0:2:3",
               "--sample", "4", "--out", str(tmp_path / "r.csv")])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if not line.startswith("spacegen: generating")]
    assert rc == 2 and lines == ["spacegen: error: --vary wx: given twice"], err


def test_a_part_that_cannot_be_combined_is_named_in_one_error(tmp_path, client):
    """Damaged after the run's start (between the check and the end): the error names the part."""
    _, parts = _study(tmp_path, client)
    part = parts / "chunk-000002.parquet"
    data = bytearray(part.read_bytes())
    data[4:12] = b"\xff" * 8
    part.write_bytes(bytes(data))
    with pytest.raises(SpacegenError, match=r"chunk-000002\.parquet: cannot read the part file"):
        combine(parts, 3)
