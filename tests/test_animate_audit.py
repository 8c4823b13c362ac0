"""``spacegen animate`` and the command line's top help: an audit's findings.

--smooth without --motion; the first frame's check when the trajectory starts before the
motion; the --motion hint for a model without joints; RST markup in ``spacegen -h``; the
GIF's --fps limit and the frame limit refused before any warning; a time span that
overflows the frame count."""

import warnings

import numpy as np
import pytest

from generator import animate as A
from generator import simulate as S
from generator.cli import main
from generator.errors import SpacegenError
from generator.model import load_model
from tests.conftest import ROOT

NO_JOINTS = ROOT / "tests" / "data" / "no_joints.toml"


def _motion_csv(path, t, q, qd=None, qdd=None):
    cols = ["t", "q1"] + (["q1_d"] if qd is not None else []) + (["q1_dd"] if qdd is not None else [])
    data = [c for c in (t, q, qd, qdd) if c is not None]
    path.write_text(",".join(cols) + "\n" + "".join(",".join(repr(float(x)) for x in row) + "\n"
                                                    for row in zip(*data)))


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 0.3 s flight of two_link written by 'spacegen simulate --out', with its motion file."""
    d = tmp_path_factory.mktemp("flight")
    t = np.linspace(0.0, 0.3, 31)
    _motion_csv(d / "m.csv", t, 1.5 * np.sin(6 * t))
    assert main(["simulate", "two_link", "--motion", str(d / "m.csv"), "--twist", "1,2,3,0,0,1",
                 "--out", str(d / "traj.csv")]) == 0
    return d


def _one_error(capsys, rc, start):
    text = capsys.readouterr()
    assert rc == 2, text.err
    assert len(text.err.splitlines()) == 1 and text.err.startswith(start), text.err
    assert "Traceback" not in text.err and text.out == ""
    return text.err


def test_smooth_without_motion_is_an_error(tmp_path, capsys, flight):
    """--smooth smooths the motion file; without --motion it was silently ignored."""
    out = tmp_path / "f.gif"
    for value in ("0.1", "0"):
        rc = main(["animate", str(flight / "traj.csv"), "--model", "two_link", "--smooth", value,
                   "-o", str(out), "--fps", "5"])
        _one_error(capsys, rc, "spacegen: error: --smooth: ")
    assert not list(tmp_path.iterdir())
    # before any work: not even the trajectory is read
    rc = main(["animate", str(tmp_path / "missing.csv"), "--model", "two_link", "--smooth", "0.1",
               "-o", str(out)])
    _one_error(capsys, rc, "spacegen: error: --smooth: ")
    # with --motion it is still accepted
    assert main(["animate", str(flight / "traj.csv"), "--model", "two_link", "--motion", str(flight / "m.csv"),
                 "--smooth", "0", "-o", str(out), "--fps", "5"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert out.is_file()


def test_a_trajectory_that_starts_before_the_motion_is_checked_with_the_limbs_held(tmp_path, capsys):
    """The flight keeps its limbs at rest (q = qd = qdd = 0) until t = 0.1 s, then q1 =
    1.5 (t - 0.1)^3.  Its motion file from 0.1 s on (at rest there) is the flight's motion;
    before it the limbs are held at its first sample, at rest, as they were.  The check took
    qd at t = 0 from the first spline piece continued backwards (4.5 (0 - 0.1)^2 rad/s) while
    q was held, and warned of an angular momentum that matched."""
    t = np.round(np.linspace(0.0, 0.4, 41), 12)
    x = np.maximum(t - 0.1, 0.0)
    _motion_csv(tmp_path / "full.csv", t, 1.5 * x ** 3, 4.5 * x ** 2, 9.0 * x)
    late = t >= 0.1 - 1e-12
    _motion_csv(tmp_path / "late.csv", t[late], 1.5 * x[late] ** 3, 4.5 * x[late] ** 2, 9.0 * x[late])
    traj = tmp_path / "traj.csv"
    assert main(["simulate", "two_link", "--motion", str(tmp_path / "full.csv"), "--twist", "1,2,3,0,0,1",
                 "--out", str(traj)]) == 0
    capsys.readouterr()
    out = tmp_path / "f.gif"
    assert main(["animate", str(traj), "--model", "two_link", "--motion", str(tmp_path / "late.csv"),
                 "-o", str(out), "--fps", "5"]) == 0
    err = capsys.readouterr().err
    assert "angular momentum" not in err and "centre of mass" not in err, err
    assert "outlasts" in err and "held at its ends" in err, err
    # a motion that really differs at the start is still warned about: this one is moving
    # at t = 0 (q1 = 0.1 t), where the flight's limbs were at rest
    _motion_csv(tmp_path / "other.csv", t, 0.1 * t, np.full_like(t, 0.1), np.zeros_like(t))
    assert main(["animate", str(traj), "--model", "two_link", "--motion", str(tmp_path / "other.csv"),
                 "-o", str(out), "--fps", "5"]) == 0
    assert "the trajectory's angular momentum at t = 0 s is not the one" in capsys.readouterr().err


def test_a_model_without_joints_is_not_told_to_give_a_motion(tmp_path, capsys, flight):
    """A model with no joints has no limbs and no motion to give: the warning of a
    trajectory of another model said 'give its motion file with --motion' and 'with the
    limbs at rest at q = 0'."""
    out = tmp_path / "f.gif"
    assert main(["animate", str(flight / "traj.csv"), "--model", str(NO_JOINTS), "-o", str(out), "--fps", "5"]) == 0
    err = capsys.readouterr().err
    assert "spacegen: warning: the trajectory's angular momentum at t = 0 s is not the one of model 'no_joints'" in err
    assert "--motion" not in err and "limbs" not in err and "q = 0" not in err, err
    assert "another model?" in err
    # a model with joints is still told
    assert main(["animate", str(flight / "traj.csv"), "--model", "two_link", "-o", str(out), "--fps", "5"]) == 0
    assert "give its motion file with --motion" in capsys.readouterr().err


def test_the_top_help_is_plain_text(capsys):
    """'spacegen -h' printed the module docstring's RST: "The ``spacegen`` command line"."""
    with pytest.raises(SystemExit) as exc:
        main(["-h"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "The spacegen command line" in out, out
    assert "``" not in out and ":mod:" not in out, out


def test_a_gif_above_50_fps_is_refused_before_any_warning(tmp_path, capsys, flight):
    """--fps 60 for a GIF was refused only after the trajectory and the motion were read
    and the check's warnings printed (here: no --motion for two_link)."""
    rc = main(["animate", str(flight / "traj.csv"), "--model", "two_link", "-o", str(tmp_path / "f.gif"),
               "--fps", "60"])
    _one_error(capsys, rc, "spacegen: error: --fps 60: a GIF holds at most 50 frames per second")
    assert not list(tmp_path.iterdir())


def test_too_many_frames_are_refused_before_any_warning(tmp_path, capsys, flight):
    """A 3000 s flight at 50 fps is 150001 frames, over the limit; the error came after the
    warnings of the check (here: no --motion for two_link)."""
    lines = (flight / "traj.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[0] == "t"
    rows = [line.split(",") for line in lines[1:]]
    long = tmp_path / "long.csv"
    long.write_text(lines[0] + "\n" + "".join(",".join([repr(float(r[0]) * 10000)] + r[1:]) + "\n" for r in rows))
    rc = main(["animate", str(long), "--model", "two_link", "-o", str(tmp_path / "f.gif"), "--fps", "50"])
    err = _one_error(capsys, rc, "spacegen: error: --fps 50: ")
    # a GIF holds all its frames in memory until written: its limit is lower than an MP4's
    assert "150001 frames for 3000 s of flight; the limit is 2000 for a GIF (use a lower --fps, or write an MP4)" \
        in err, err
    traj = A.read_trajectory(long, load_model("two_link"))
    with pytest.raises(SpacegenError, match=r"150001 frames for 3000 s of flight; the limit is 20000 \(use a lower"):
        A.frame_rows(traj, 50, tmp_path / "f.mp4")
    with pytest.raises(SpacegenError, match="3001 frames for 3000 s of flight; the limit is 2000 for a GIF"):
        A.frame_rows(traj, 1, tmp_path / "f.gif")
    assert len(A.frame_rows(traj, 1, tmp_path / "f.mp4")[0]) == 3001
    assert len(A.frame_rows(traj, 0.5, tmp_path / "f.gif")[0]) == 1501
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.csv"]


def test_a_time_span_beyond_a_double_is_one_error_line(tmp_path, capsys, flight):
    """t from -1e308 to 1e308: the step is infinite, and the number of frames was int(inf),
    an OverflowError traceback (after numpy's overflow warnings)."""
    lines = (flight / "traj.csv").read_text().splitlines()
    rows = [line.split(",") for line in lines[1:3]]
    rows[0][0], rows[1][0] = "-1e308", "1e308"
    wide = tmp_path / "wide.csv"
    wide.write_text(lines[0] + "\n" + "".join(",".join(r) + "\n" for r in rows))
    with warnings.catch_warnings():
        warnings.simplefilter("error")     # no numpy RuntimeWarning on stderr either
        rc = main(["animate", str(wide), "--model", "two_link", "-o", str(tmp_path / "f.gif"), "--fps", "5"])
    err = _one_error(capsys, rc, f"spacegen: error: {wide}: line 3, column t: ")
    assert "beyond a double" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wide.csv"]


def test_frame_rows_of_a_span_beyond_a_double_is_a_spacegen_error(flight):
    """frame_rows (the API) of a trajectory from -1e308 to 1e308 s: int(inf) was an
    OverflowError."""
    model = load_model("two_link")
    rows = A.read_trajectory(flight / "traj.csv", model).rows[:2].copy()
    rows[:, 0] = [-1e308, 1e308]
    traj = S.Trajectory(model, "?", 1.0, rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SpacegenError, match=r"--fps 5: too many frames for inf s of flight; the limit is"):
            A.frame_rows(traj, 5.0)
