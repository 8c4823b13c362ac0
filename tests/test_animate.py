"""``spacegen animate``: the frames, the segment geometry, the checks and the errors."""

import sys

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from generator import animate as A
from generator.build import compiled
from generator.cli import main
from generator.errors import SpacegenError
from generator.model import load_model


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 0.3 s flight of two_link written by 'spacegen simulate --out', with its motion file."""
    d = tmp_path_factory.mktemp("flight")
    t = np.linspace(0.0, 0.3, 31)
    with open(d / "m.csv", "w") as f:
        f.write("t,q1\n" + "".join(f"{x!r},{float(1.5 * np.sin(6 * x))!r}\n" for x in map(float, t)))
    assert main(["simulate", "two_link", "--motion", str(d / "m.csv"), "--twist", "1,2,3,0,0,1",
                 "--out", str(d / "traj.csv")]) == 0
    return d


def test_ellipsoid_has_the_inertia_of_the_solid_ellipsoid():
    """A solid ellipsoid of semi-axes a, b, c has I = m/5 diag(b^2+c^2, a^2+c^2, a^2+b^2)
    about its centre; turned by R, R I R^T.  ellipsoid() gives back the axes and directions."""
    m, axes = 3.0, np.array([0.1, 0.25, 0.4])
    R = Rotation.from_euler("zyx", [0.3, -0.7, 1.1]).as_matrix()
    I = R @ np.diag(m / 5 * np.array([axes[1] ** 2 + axes[2] ** 2, axes[0] ** 2 + axes[2] ** 2,
                                      axes[0] ** 2 + axes[1] ** 2])) @ R.T
    got, Rg = A.ellipsoid(m, I)
    order = np.argsort(got)
    assert np.allclose(got[order], axes, rtol=1e-12)
    for k, j in enumerate(order):
        assert abs(abs(Rg[:, j] @ R[:, k]) - 1) < 1e-12


def test_inertia_matrix_follows_the_model_order():
    assert np.array_equal(A.inertia_matrix([1, 2, 3, 4, 5, 6]), [[1, 4, 6], [4, 2, 5], [6, 5, 3]])


def test_body_poses_equal_the_generated_c():
    model = load_model("two_link")
    cm, _ = compiled(model)
    M01 = np.eye(4)
    M01[:3, :3] = Rotation.from_euler("xyz", [0.4, -0.2, 1.0]).as_matrix()
    M01[:3, 3] = [0.1, -0.3, 2.0]
    got = A.body_poses(model, M01, np.array([0.7]))
    assert np.allclose(np.stack(got), cm.body_poses(M01, [0.7]), atol=1e-13)


def test_frames_are_the_flight_at_fps(flight):
    model = load_model("two_link")
    traj = A.read_trajectory(flight / "traj.csv", model)
    times, idx = A.frame_rows(traj, 25.0)
    assert len(times) == 8 and np.allclose(times, np.arange(8) / 25)
    assert np.abs(traj.t[idx] - times).max() <= traj.dt / 2 + 1e-12


@pytest.mark.slow
def test_animate_writes_a_gif_of_every_frame(tmp_path, capsys, flight):
    out = tmp_path / "f.gif"
    rc = main(["animate", str(flight / "traj.csv"), "--model", "two_link", "--motion", str(flight / "m.csv"),
               "-o", str(out), "--fps", "20", "--style", "ellipsoids"])
    text = capsys.readouterr()
    assert rc == 0, text.err
    assert "warning" not in text.err
    assert "7 frames at 20 fps (ellipsoids)" in text.out
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 7
    assert [p.name for p in tmp_path.iterdir()] == ["f.gif"]


def test_a_motion_or_model_that_does_not_match_is_warned_about(tmp_path, capsys, flight):
    out = tmp_path / "f.gif"
    assert main(["animate", str(flight / "traj.csv"), "--model", "two_link", "-o", str(out), "--fps", "5"]) == 0
    err = capsys.readouterr().err
    assert "spacegen: warning: the trajectory's angular momentum at t = 0 s is not the one of model" in err
    assert "with the limbs at rest at q = 0: the limbs of the flight moved? give its motion file with --motion" in err
    with Image.open(out) as im:
        assert im.n_frames == 2


@pytest.mark.parametrize("setup, args, message", [
    (None, ["-o", "f.png"], "f.png: the animation must end with .gif or .mp4"),
    (None, ["-o", "f.gif", "--fps", "0"], "--fps 0: must be "),
    ("bad", ["-o", "f.gif"], "missing columns"),
    ("short", ["-o", "f.gif"], "1 row; a flight needs at least 2"),
    (None, ["-o", "f.gif", "--fps", "200000"], "--fps 200000: must be "),
])
def test_animate_errors(tmp_path, capsys, flight, setup, args, message):
    traj = flight / "traj.csv"
    if setup == "bad":
        traj = tmp_path / "bad.csv"
        traj.write_text("t,M00\n0,1\n0.1,1\n")
    elif setup == "short":
        traj = tmp_path / "short.csv"
        lines = (flight / "traj.csv").read_text().splitlines()
        traj.write_text("\n".join(lines[:2]) + "\n")
    rc = main(["animate", str(traj), "--model", "two_link", *[str(tmp_path / a) if a.startswith("f.") else a
                                                             for a in args]])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and message in err, err
    assert not list(tmp_path.glob("f.*"))


def test_mp4_needs_ffmpeg(tmp_path, capsys, flight, monkeypatch):
    from matplotlib import animation
    monkeypatch.setattr(animation.writers, "is_available", lambda name: False)
    rc = main(["animate", str(flight / "traj.csv"), "--model", "two_link", "-o", str(tmp_path / "f.mp4")])
    err = capsys.readouterr().err
    assert rc == 2 and "writing MP4 needs ffmpeg on the PATH" in err and len(err.strip().splitlines()) == 1


def test_without_matplotlib_one_line(tmp_path, capsys, flight, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    rc = main(["animate", str(flight / "traj.csv"), "--model", "two_link", "-o", str(tmp_path / "f.gif")])
    err = capsys.readouterr().err
    assert rc == 2 and err.strip() == "spacegen: error: spacegen animate needs matplotlib (pip install 'spacegen[plot]')"


def test_the_slowest_fps_is_a_frame_that_a_gif_holds(tmp_path, capsys, flight):
    """A GIF frame lasts at most 65535 hundredths of a second: Pillow raised OverflowError
    for --fps 0.001 (1000 s); MIN_FPS is written."""
    assert int(int(1000 / A.MIN_FPS) / 10) <= 0xFFFF
    model = load_model("two_link")
    traj = A.read_trajectory(flight / "traj.csv", model)
    for fps in (A.MIN_FPS / 2, 0.0, -1.0, float("nan"), A.MAX_FPS * 1.01):
        with pytest.raises(SpacegenError, match=r"--fps .*: must be from 0.002 \(a frame lasts at most 500 s\)"):
            A.animate(traj, model, tmp_path / "slow.gif", fps=fps)
    assert not list(tmp_path.iterdir())
    rc = main(["animate", str(flight / "traj.csv"), "--model", "two_link", "--motion", str(flight / "m.csv"),
               "-o", str(tmp_path / "slow.gif"), "--fps", "0.001"])
    err = capsys.readouterr().err
    assert rc == 2 and err == "spacegen: error: --fps 0.001: must be from 0.002 (a frame lasts at most 500 s) to 240\n"
    assert not list(tmp_path.iterdir())
    assert A.animate(traj, model, tmp_path / "slow.gif", fps=A.MIN_FPS) == 1
    with Image.open(tmp_path / "slow.gif") as im:
        assert im.format == "GIF" and im.info["duration"] == 1000 / A.MIN_FPS


def test_a_missing_output_folder_is_refused_before_the_trajectory_is_read(tmp_path, capsys):
    """It was refused when the finished animation was written; now before any work, so
    even a bad trajectory is not read."""
    bad = tmp_path / "bad.csv"
    bad.write_text("t,M00\n0,1\n0.1,1\n")
    out = tmp_path / "nope" / "f.gif"
    rc = main(["animate", str(bad), "--model", "two_link", "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err == f"spacegen: error: {out}: the folder {out.parent} does not exist; nothing was written\n"
    (tmp_path / "file").write_text("x")
    with pytest.raises(SpacegenError, match="the folder .*file is not a folder"):
        A.check_output(tmp_path / "file" / "f.gif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "file"]
