"""The one writer of output files (generator/fileio.py)."""

import os
import stat
from pathlib import Path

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


# ----------------------------------------------------------------------------- the transaction

def _olds(folder, names):
    for n in names:
        (folder / n).write_text(f"old {n}\n")


def _assert_untouched(folder, names):
    assert sorted(p.name for p in folder.iterdir()) == sorted(names), "a temporary file was left behind"
    for n in names:
        assert (folder / n).read_text() == f"old {n}\n", n


def _failing_replace(monkeypatch, fail_on: int, exc):
    real = os.replace
    calls = []

    def replace(src, dst, *a, **k):
        calls.append(dst)
        if len(calls) == fail_on:
            raise exc
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)
    return calls


NAMES = ["a.h", "a.c", "b.txt"]


def test_a_failed_rename_puts_back_the_files_already_renamed(tmp_path, monkeypatch):
    from generator.fileio import transaction

    _olds(tmp_path, NAMES[:2])        # b.txt is new: it must be gone again
    calls = _failing_replace(monkeypatch, 3, OSError(28, "No space left on device"))
    with pytest.raises(SpacegenError) as err:
        with transaction() as tx:
            for n in NAMES:
                tx.add(tmp_path / n, f"new {n}\n")
    assert len(calls) == 3
    assert str(err.value) == (f"{tmp_path / 'b.txt'}: cannot write the output: No space left on device;"
                              " nothing was written")
    _assert_untouched(tmp_path, NAMES[:2])


def test_keyboard_interrupt_mid_commit_leaves_the_old_files(tmp_path, monkeypatch):
    from generator.fileio import transaction

    _olds(tmp_path, NAMES)
    _failing_replace(monkeypatch, 2, KeyboardInterrupt())
    with pytest.raises(KeyboardInterrupt):
        with transaction() as tx:
            for n in NAMES:
                tx.add(tmp_path / n, f"new {n}\n")
    _assert_untouched(tmp_path, NAMES)


def test_ctrl_c_during_the_renames_is_held_then_undoes_them(tmp_path, monkeypatch):
    import signal

    from generator.fileio import transaction

    _olds(tmp_path, NAMES)
    real = os.replace
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 1:
            os.kill(os.getpid(), signal.SIGINT)     # a real Ctrl-C, between two renames
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        with transaction() as tx:
            for n in NAMES:
                tx.add(tmp_path / n, f"new {n}\n")
    assert len(calls) == 3, "the interrupt must not stop the renames half-way"
    _assert_untouched(tmp_path, NAMES)


def test_keyboard_interrupt_while_staging_leaves_nothing(tmp_path):
    from generator.fileio import transaction

    _olds(tmp_path, NAMES[:1])

    def writer(fh):
        fh.write("half of it")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        with transaction() as tx:
            tx.add(tmp_path / "a.h", "new\n")
            tx.add(tmp_path / "sub" / "deeper" / "b.txt", writer, make_folders=True)
    _assert_untouched(tmp_path, NAMES[:1])


def test_a_full_disk_while_writing_changes_nothing(tmp_path, monkeypatch):
    from generator.fileio import transaction

    _olds(tmp_path, NAMES)
    real = os.write
    state = {"n": 0}

    def write(fd, data):
        state["n"] += 1
        if state["n"] == 2:
            raise OSError(28, "No space left on device")
        return real(fd, data)

    monkeypatch.setattr(os, "write", write)
    with pytest.raises(SpacegenError, match=r"b\.txt: cannot write the plot: No space left on device; nothing"):
        with transaction() as tx:
            tx.add(tmp_path / "a.h", "new\n")
            tx.add(tmp_path / "b.txt", b"\x89PNG", "the plot")
    _assert_untouched(tmp_path, NAMES)


def test_partial_writes_are_completed(tmp_path, monkeypatch):
    real = os.write
    monkeypatch.setattr(os, "write", lambda fd, data: real(fd, bytes(data[:3])))
    text = "".join(f"line {i}\n" for i in range(5000))
    write_text(tmp_path / "x.csv", text)
    assert (tmp_path / "x.csv").read_text() == text


def test_a_write_protected_old_file_is_refused_before_anything_changes(tmp_path):
    from generator.fileio import transaction

    _olds(tmp_path, NAMES)
    (tmp_path / "b.txt").chmod(0o444)
    with pytest.raises(SpacegenError, match=r"b\.txt: is write-protected \(mode 0444\); nothing was written"):
        with transaction() as tx:
            for n in NAMES:
                tx.add(tmp_path / n, f"new {n}\n")
    _assert_untouched(tmp_path, NAMES)


def test_an_unwritable_folder_changes_nothing(tmp_path, monkeypatch):
    from generator.fileio import transaction

    (tmp_path / "ro").mkdir()
    _olds(tmp_path, NAMES[:1])
    real = os.open

    def refusing(path, flags, *a, **k):      # as a read-only folder answers (also to root)
        if Path(path).parent.name == "ro" and flags & os.O_CREAT:
            raise PermissionError(13, "Permission denied")
        return real(path, flags, *a, **k)

    monkeypatch.setattr(os, "open", refusing)
    with pytest.raises(SpacegenError, match=r"ro/b\.txt: cannot write the output in .*ro: Permission denied"):
        with transaction() as tx:
            tx.add(tmp_path / "a.h", "new\n")
            tx.add(tmp_path / "ro" / "b.txt", "new\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.h", "ro"] and not list((tmp_path / "ro").iterdir())
    assert (tmp_path / "a.h").read_text() == "old a.h\n"


def test_folders_made_for_a_failed_transaction_are_removed(tmp_path):
    from generator.fileio import transaction

    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "blocker").mkdir()
    with pytest.raises(SpacegenError, match="blocker: is a folder; nothing was written"):
        with transaction() as tx:
            tx.add(tmp_path / "new" / "deeper" / "a.txt", "a\n", make_folders=True)
            tx.add(tmp_path / "x" / "blocker", "b\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x"]


def test_one_file_given_twice_is_refused(tmp_path):
    from generator.fileio import transaction

    (tmp_path / "real.csv").write_text("old\n")
    (tmp_path / "link.csv").symlink_to(tmp_path / "real.csv")
    with pytest.raises(SpacegenError, match="link.csv: is also .*real.csv, given as another output"):
        with transaction() as tx:
            tx.add(tmp_path / "real.csv", "1\n")
            tx.add(tmp_path / "link.csv", "2\n")
    assert (tmp_path / "real.csv").read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "real.csv"]


def test_a_device_is_written_after_the_files_and_its_failure_undoes_them(tmp_path):
    from generator.fileio import transaction

    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    _olds(tmp_path, NAMES[:1])
    with pytest.raises(SpacegenError, match="/dev/full: cannot write the series: No space left on device"):
        with transaction() as tx:
            tx.add(tmp_path / "a.h", "new\n")
            tx.add("/dev/full", "x" * 100, "the series")
    _assert_untouched(tmp_path, NAMES[:1])
