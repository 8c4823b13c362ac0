"""The one writer of output files (generator/fileio.py)."""

import os
import stat

import pytest

from generator.errors import SpacegenError
from generator.fileio import atomic_open, write_text
from tests.conftest import ROOT


def test_new_file_gets_the_umask_mode_and_an_old_file_keeps_its_mode(tmp_path):
    old = os.umask(0o022)
    try:
        write_text(tmp_path / "new.txt", "a\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.txt").stat().st_mode) == 0o644
    kept = tmp_path / "kept.txt"
    kept.write_text("old\n")
    kept.chmod(0o640)
    write_text(kept, "new\n")
    assert kept.read_text() == "new\n" and stat.S_IMODE(kept.stat().st_mode) == 0o640


def test_a_symbolic_link_is_written_through(tmp_path):
    target = tmp_path / "real.toml"
    target.write_text("old\n")
    link = tmp_path / "link.toml"
    link.symlink_to(target)
    write_text(link, "new\n")
    assert link.is_symlink() and target.read_text() == "new\n"


def test_a_device_is_written_to_not_replaced():
    write_text(os.devnull, "discarded\n")
    assert stat.S_ISCHR(os.stat(os.devnull).st_mode)


def test_a_failure_leaves_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic_open(path) as fh:
            fh.write("half")
            raise RuntimeError("stopped")
    assert path.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]


def test_bad_places_are_named(tmp_path):
    with pytest.raises(SpacegenError, match="is a folder"):
        write_text(tmp_path, "x")
    with pytest.raises(SpacegenError, match="the folder .* does not exist"):
        write_text(tmp_path / "missing" / "x.txt", "x")


def test_an_output_may_not_be_the_input(tmp_path, capsys):

    from generator.cli import main

    model = tmp_path / "m.toml"
    text = (ROOT / "generator" / "models" / "two_link.toml").read_text()
    model.write_text(text)
    link = tmp_path / "link.toml"
    link.symlink_to(model)
    for args in (["lock", str(model), "--lock", "q1=0.1", "-o", str(model)],
                 ["export", str(model), "--format", "urdf", "-o", str(link)]):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert "is the input" in err and len(err.strip().splitlines()) == 1
        assert model.read_text() == text
    urdf = tmp_path / "m.urdf"
    assert main(["export", str(model), "-o", str(urdf)]) == 0
    before = urdf.read_text()
    assert main(["import", str(urdf), "--format", "urdf", "-o", str(urdf)]) == 2
    assert "is the input" in capsys.readouterr().err and urdf.read_text() == before
