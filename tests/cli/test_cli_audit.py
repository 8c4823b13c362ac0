"""The command line's own layer: what it prints of the paths it is given, the GIF's timing,
and the outputs of import and export of files whose names are not UTF-8."""

import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from generator import animate as A
from generator import cli
from tests.conftest import ROOT

TWO_LINK = ROOT / "generator" / "models" / "two_link.toml"


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """A 0.1 s flight of two_link written by 'spacegen simulate --out', with its motion file."""
    d = tmp_path_factory.mktemp("flight")
    t = np.linspace(0.0, 0.1, 11)
    (d / "m.csv").write_text("t,q1\n" + "".join(f"{x!r},{float(np.sin(6 * x))!r}\n" for x in map(float, t)))
    assert cli.main(["simulate", "two_link", "--motion", str(d / "m.csv"), "--twist", "1,2,3,0,0,1",
                     "--out", str(d / "traj.csv")]) == 0
    return d


@pytest.mark.parametrize("name", ["m[red].toml", "m[/b].toml", "m:thumbs_up:.toml"])
def test_check_prints_the_model_path_as_given(tmp_path, capsys, name):
    """The path went through rich's markup: '[red]' vanished from it, '[/b]' was a
    MarkupError traceback, ':thumbs_up:' became an emoji."""
    folder = tmp_path / "m["
    folder.mkdir()
    model = tmp_path / name if "/" not in name else folder / "b].toml"
    model.write_text(TWO_LINK.read_text())
    arg = str(tmp_path / name)
    assert os.path.samefile(arg, model)
    assert cli.main(["check", arg]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == f"model 'two_link' ({arg}): OK", out


def test_generate_prints_the_output_folder_as_given(tmp_path, capsys):
    """'[/x]' in -o was a traceback after the files were written (exit status 1)."""
    out = tmp_path / "out[/x]"
    assert cli.main(["generate", "two_link", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert f" into {out}/\n" in text, text
    assert (out / "two_link.h").is_file()


def test_gif_frames_keep_to_the_flight_time(tmp_path, capsys, flight):
    """Each frame k of a GIF is shown from k / fps on, to the hundredth of a second that the
    GIF keeps: matplotlib's writer made every frame int(1000 / fps) ms, cut to 30 ms at
    30 fps, so the animation ran 10% fast."""
    out = tmp_path / "f.gif"
    assert cli.main(["animate", str(flight / "traj.csv"), "--model", "two_link", "--motion",
                     str(flight / "m.csv"), "-o", str(out), "--fps", "30"]) == 0
    assert "4 frames at 30 fps" in capsys.readouterr().out
    with Image.open(out) as im:
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
    assert sum(durations) == pytest.approx(4 / 30 * 1000, abs=5), durations
    assert min(durations) >= 20, durations


@pytest.mark.parametrize("fps", ["60", "240"])
def test_a_gif_faster_than_it_plays_is_refused(tmp_path, capsys, flight, fps):
    """--fps 60 gave frames of one hundredth of a second, which viewers show for a tenth
    (the GIF played 6 times too slowly); --fps 240 gave frames of no length at all."""
    out = tmp_path / "f.gif"
    rc = cli.main(["animate", str(flight / "traj.csv"), "--model", "two_link", "--motion", str(flight / "m.csv"),
                   "-o", str(out), "--fps", fps])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith(f"spacegen: error: --fps {fps}: a GIF holds at most 50 frames per second")
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_gif_durations_are_whole_hundredths_that_add_up():
    for fps in (A.MIN_FPS, 0.3, 7.0, 24.0, 29.97, 30.0, 49.0, A.MAX_GIF_FPS):
        for n in (1, 2, 31, 1000):
            d = A.gif_durations(n, fps)
            assert len(d) == n and all(x % 10 == 0 and x >= 20 for x in d), (fps, n)
            assert abs(sum(d) - 1000 * n / fps) <= 5, (fps, n)


@pytest.fixture
def latin1_name(tmp_path):
    """A file name that is not UTF-8 (Latin-1's 'é'), as Python sees it: a surrogate escape."""
    name = os.fsdecode(b"mod\xe9le")
    try:
        (tmp_path / "probe").write_text("x")
        open(tmp_path / (name + ".probe"), "w").close()
    except (OSError, UnicodeError):
        pytest.skip("this file system takes only UTF-8 names")
    return name


def test_export_of_a_model_whose_file_name_is_not_utf8(tmp_path, capsys, latin1_name):
    """The exporters name the model file in a comment: writing it was a UnicodeEncodeError
    traceback (surrogates not allowed)."""
    model = tmp_path / f"{latin1_name}.toml"
    model.write_text(TWO_LINK.read_text())
    for suffix in (".urdf", ".bioMod"):
        out = tmp_path / f"out{suffix}"
        assert cli.main(["export", str(model), "-o", str(out)]) == 0, capsys.readouterr().err
        assert capsys.readouterr().err == ""
        out.read_bytes().decode("utf-8")
        back = tmp_path / f"back{suffix}.toml"
        assert cli.main(["import", str(out), "-o", str(back)]) == 0
        capsys.readouterr()
        assert cli.main(["check", str(back)]) == 0
        assert "total mass: 20 kg" in capsys.readouterr().out


def test_lock_of_a_model_whose_file_name_is_not_utf8(tmp_path, capsys, latin1_name):
    """lock names the model file in its output's header, as export does: the same traceback."""
    model = tmp_path / f"{latin1_name}.toml"
    model.write_text(TWO_LINK.read_text())
    out = tmp_path / "locked.toml"
    assert cli.main(["lock", str(model), "--lock", "q1", "-o", str(out)]) == 0, capsys.readouterr().err
    assert capsys.readouterr().err == ""
    out.read_bytes().decode("utf-8")
    assert cli.main(["check", str(out)]) == 0
    assert "joint coordinates: 0" in capsys.readouterr().out


def _spacegen(*argv, cwd):
    """The command in a process of its own whose stdout refuses what is not UTF-8, as it
    does in a UTF-8 locale such as en_US.UTF-8 (Python's own C locale escapes it)."""
    env = {**os.environ, "PYTHONIOENCODING": "utf-8:strict"}
    return subprocess.run([sys.executable, "-m", "generator.cli", *argv], cwd=cwd, env=env,
                          capture_output=True, timeout=300, check=False)


def test_import_of_a_file_whose_name_is_not_utf8(tmp_path, capsys, latin1_name):
    """The model file names the imported file in its header comment: a traceback, as for
    export, and nothing written; then the report on stdout, which names it too, was one."""
    urdf = tmp_path / "two_link.urdf"
    assert cli.main(["export", "two_link", "-o", str(urdf)]) == 0
    urdf.rename(tmp_path / f"{latin1_name}.urdf")
    run = _spacegen("import", f"{latin1_name}.urdf", "-o", "m.toml", cwd=tmp_path)
    assert run.returncode == 0 and run.stderr == b"", run.stderr.decode(errors="replace")
    assert run.stdout.startswith(b"imported mod\xe9le.urdf (urdf) as model 'two_link'")
    (tmp_path / "m.toml").read_bytes().decode("utf-8")
    capsys.readouterr()
    assert cli.main(["check", str(tmp_path / "m.toml")]) == 0
    assert "total mass: 20 kg" in capsys.readouterr().out


def test_check_of_a_model_whose_file_name_is_not_utf8(tmp_path, latin1_name):
    (tmp_path / f"{latin1_name}.toml").write_text(TWO_LINK.read_text())
    run = _spacegen("check", f"{latin1_name}.toml", cwd=tmp_path)
    assert run.returncode == 0 and run.stderr == b"", run.stderr.decode(errors="replace")
    assert run.stdout.startswith(b"model 'two_link' (mod\xe9le.toml): OK\n")


@pytest.mark.parametrize("reads", [True, False])
def test_ffmpeg_that_fails_is_one_error_line(tmp_path, capsys, flight, monkeypatch, reads):
    """An ffmpeg that exits with an error (a build without an H.264 encoder), after reading
    the frames or before: matplotlib's CalledProcessError was a traceback."""
    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\n" + ("cat > /dev/null\n" if reads else "")
                    + "echo \"Unknown encoder 'h264'\" >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    out = tmp_path / "f.mp4"
    rc = cli.main(["animate", str(flight / "traj.csv"), "--model", "two_link", "--motion", str(flight / "m.csv"),
                   "-o", str(out), "--fps", "10"])
    err = capsys.readouterr().err
    assert rc == 2 and err == (f"spacegen: error: {out}: ffmpeg failed (exit status 1): Unknown encoder 'h264';"
                               " nothing was written\n"), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bin"]
