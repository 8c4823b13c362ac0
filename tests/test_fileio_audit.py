"""generator/fileio.py against the README's promises about outputs (an audit).

Each test states what the README (the bullets after the command table) promises;
none of them takes the expected result from the code's own output."""

import errno
import os
import signal
import stat
import subprocess
import sys

import pytest

from generator.errors import SpacegenError
from generator.fileio import transaction, write_text
from tests.conftest import ROOT
from tests.test_fileio import _assert_untouched, _olds


def _name_max(folder) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


# ----------------------------------------------------------------------------- long names

def test_a_name_of_the_longest_allowed_length_is_written_and_replaced(tmp_path):
    """Any name the file system takes can be an output: the temporary file beside it must
    not be the one that is too long."""
    longest = "x" * (_name_max(tmp_path) - 4) + ".csv"
    path = tmp_path / longest
    write_text(path, "new\n")
    assert path.read_text() == "new\n"
    path.chmod(0o600)
    write_text(path, "newer\n")                        # replacing it needs a backup name too
    assert path.read_text() == "newer\n" and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert [p.name for p in tmp_path.iterdir()] == [longest]


def test_a_long_non_ascii_name_counts_in_bytes(tmp_path):
    name = "\u00e9" * ((_name_max(tmp_path) - 4) // 2) + ".txt"     # two UTF-8 bytes each
    assert len(os.fsencode(name)) <= _name_max(tmp_path)
    write_text(tmp_path / name, "new\n")
    assert (tmp_path / name).read_text() == "new\n" and [p.name for p in tmp_path.iterdir()] == [name]


def test_long_names_in_a_failed_set_get_their_old_content_back(tmp_path, monkeypatch):
    names = ["a" * (_name_max(tmp_path) - 2) + ".h", "b" * (_name_max(tmp_path) - 2) + ".c"]
    _olds(tmp_path, names)
    real = os.replace
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(SpacegenError, match=r"b+\.c: cannot write the output: No space left on device"):
        with transaction() as tx:
            for n in names:
                tx.add(tmp_path / n, "new\n")
    _assert_untouched(tmp_path, names)


def test_a_name_too_long_is_one_error_line_naming_the_output_through_the_cli(tmp_path, capsys):
    from generator.cli import main

    ok = tmp_path / ("m" * (_name_max(tmp_path) - 5) + ".urdf")
    assert main(["export", "two_link", "--format", "urdf", "-o", str(ok)]) == 0
    assert ok.read_text().startswith("<?xml")
    capsys.readouterr()
    bad = tmp_path / ("n" * (_name_max(tmp_path) + 1))
    assert main(["export", "two_link", "--format", "urdf", "-o", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"spacegen: error: {bad}: ") and ".partial" not in err[0]
    assert [p.name for p in tmp_path.iterdir()] == [ok.name]


# ----------------------------------------------------------------------------- a folder going bad mid-way

def test_a_folder_made_read_only_mid_commit_gives_an_error_naming_the_output(tmp_path, monkeypatch):
    """As a folder made read-only after the first rename answers (also to root): the second
    rename, the restore and the clean-up all fail.  The old content cannot come back, but the
    error is a SpacegenError naming the output, and says where the old content is kept."""
    names = ["a.h", "b.h", "c.h"]
    _olds(tmp_path, names)
    real_replace, real_rename, real_unlink = os.replace, os.rename, os.unlink
    state = {"n": 0, "ro": False}

    def denied():
        return PermissionError(errno.EACCES, "Permission denied")

    def replace(src, dst):
        state["n"] += 1
        if state["n"] == 2:
            state["ro"] = True
        if state["ro"]:
            raise denied()
        return real_replace(src, dst)

    def rename(src, dst):
        if state["ro"]:
            raise denied()
        return real_rename(src, dst)

    def unlink(path, *a, **k):
        if state["ro"]:
            raise denied()
        return real_unlink(path, *a, **k)

    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr(os, "rename", rename)
    monkeypatch.setattr(os, "unlink", unlink)
    with pytest.raises(SpacegenError) as err:
        with transaction() as tx:
            for n in names:
                tx.add(tmp_path / n, f"new {n}\n")
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path / 'b.h'}: cannot write the output: Permission denied"), msg
    assert f"{tmp_path / 'a.h'} could not be restored" in msg
    kept = [p for p in tmp_path.iterdir() if p.name.startswith(".a.h.") and p.name.endswith(".old")]
    assert len(kept) == 1 and kept[0].read_text() == "old a.h\n" and str(kept[0]) in msg


def test_a_temporary_that_cannot_be_removed_does_not_hide_the_error(tmp_path, monkeypatch):
    _olds(tmp_path, ["a.h"])
    real_unlink = os.unlink

    def unlink(path, *a, **k):
        if str(path).endswith(".partial"):
            raise PermissionError(errno.EACCES, "Permission denied")
        return real_unlink(path, *a, **k)

    monkeypatch.setattr(os, "unlink", unlink)

    def writer(fh):
        fh.write("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(SpacegenError, match=r"a\.h: cannot write the output: No space left on device"):
        with transaction() as tx:
            tx.add(tmp_path / "a.h", writer)
    assert (tmp_path / "a.h").read_text() == "old a.h\n"


def test_a_failing_close_is_an_error_naming_the_output(tmp_path, monkeypatch):
    """close(2) can report a write error (EIO, ENOSPC on network file systems)."""
    _olds(tmp_path, ["a.h", "b.h"])
    real_close = os.close
    state = {"arm": False}

    def close(fd):
        real_close(fd)
        if state["arm"]:
            state["arm"] = False
            raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(os, "close", close)

    def writer(fh):
        fh.write("new\n")
        state["arm"] = True

    with pytest.raises(SpacegenError, match=r"b\.h: cannot write the output: Input/output error; nothing was written"):
        with transaction() as tx:
            tx.add(tmp_path / "a.h", "new\n")
            tx.add(tmp_path / "b.h", writer)
    _assert_untouched(tmp_path, ["a.h", "b.h"])


def test_an_output_whose_writing_failed_is_never_committed(tmp_path):
    """Staging that failed, even when the caller carries on, must not put a cut-short file
    in place: the set is refused as a whole."""
    _olds(tmp_path, ["a.h", "b.h"])

    def writer(fh):
        fh.write("half of it")
        raise ValueError("the data ran out")

    with pytest.raises(SpacegenError, match=r"b\.h: .*nothing was written"):
        with transaction() as tx:
            tx.add(tmp_path / "a.h", "new\n")
            with pytest.raises(ValueError):
                tx.add(tmp_path / "b.h", writer)
    _assert_untouched(tmp_path, ["a.h", "b.h"])


def test_a_real_ctrl_c_during_the_restore_does_not_stop_it(tmp_path, monkeypatch):
    names = ["a.h", "b.h", "c.h"]
    _olds(tmp_path, names)
    real_replace, real_rename = os.replace, os.rename
    calls = []

    def replace(src, dst):
        calls.append(dst)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_replace(src, dst)

    def rename(src, dst):
        os.kill(os.getpid(), signal.SIGINT)
        return real_rename(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises((SpacegenError, KeyboardInterrupt)):
        with transaction() as tx:
            for n in names:
                tx.add(tmp_path / n, f"new {n}\n")
    _assert_untouched(tmp_path, names)


# ----------------------------------------------------------------------------- /dev/stdout

_STDOUT_SCRIPT = """
import sys
sys.path.insert(0, {root!r})
from generator.fileio import write_text
print("before", flush=True)
write_text("/dev/stdout", "DATA\\n")
print("after", flush=True)
"""


@pytest.mark.skipif(not os.path.exists("/dev/stdout"), reason="no /dev/stdout")
@pytest.mark.parametrize("append", [True, False], ids=["appended", "redirected"])
def test_dev_stdout_redirected_to_a_file_is_written_to_in_turn(tmp_path, append):
    """``-o /dev/stdout`` writes to the command's standard output: with ``>> log`` the log
    keeps its content, and the command's own lines before and after stay where they are."""
    log = tmp_path / "log"
    log.write_text("OLD LOG\n")
    with open(log, "ab" if append else "wb") as out:
        subprocess.run([sys.executable, "-c", _STDOUT_SCRIPT.format(root=str(ROOT))], stdout=out, check=True)
    assert log.read_text() == ("OLD LOG\n" if append else "") + "before\nDATA\nafter\n"


# ----------------------------------------------------------------------------- targets that are links

def test_a_dangling_link_is_written_through_and_kept(tmp_path):
    link = tmp_path / "link.csv"
    link.symlink_to(tmp_path / "missing.csv")
    write_text(link, "new\n")
    assert link.is_symlink() and (tmp_path / "missing.csv").read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.csv", "missing.csv"]


def test_a_hard_link_to_an_input_is_the_input(tmp_path):
    text = (ROOT / "generator" / "models" / "two_link.toml").read_text()
    model = tmp_path / "m.toml"
    model.write_text(text)
    os.link(model, tmp_path / "hard.toml")
    with pytest.raises(SpacegenError, match="hard.toml: is the input"):
        write_text(tmp_path / "hard.toml", "x\n", inputs=[model])
    assert model.read_text() == text and sorted(p.name for p in tmp_path.iterdir()) == ["hard.toml", "m.toml"]


def test_a_path_through_a_linked_folder_keeps_the_link(tmp_path):
    (tmp_path / "real").mkdir()
    (tmp_path / "real" / "f.txt").write_text("old\n")
    (tmp_path / "via").symlink_to(tmp_path / "real")
    write_text(tmp_path / "via" / "f.txt", "new\n")
    assert (tmp_path / "via").is_symlink() and (tmp_path / "real" / "f.txt").read_text() == "new\n"
    assert [p.name for p in (tmp_path / "real").iterdir()] == ["f.txt"]


def test_a_fifo_is_written_to_not_replaced(tmp_path):
    import threading

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    write_text(fifo, "through the pipe\n")
    reader.join(10)
    assert got == ["through the pipe\n"] and stat.S_ISFIFO(fifo.stat().st_mode)


@pytest.mark.parametrize("mode", [0o600, 0o755, 0o640])
def test_a_replaced_file_keeps_its_mode(tmp_path, mode):
    path = tmp_path / "f"
    path.write_text("old\n")
    path.chmod(mode)
    write_text(path, "new\n")
    assert stat.S_IMODE(path.stat().st_mode) == mode and path.read_text() == "new\n"


@pytest.mark.parametrize("name", ["caf\u00e9 \u2713.csv", "two\nlines.csv"])
def test_odd_characters_in_a_name(tmp_path, name):
    write_text(tmp_path / name, "new\n")
    assert [p.name for p in tmp_path.iterdir()] == [name] and (tmp_path / name).read_text() == "new\n"


_WRITER = r"""
import os, sys, time
from pathlib import Path
from generator import fileio
folder, who, marks = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
if who == "A":
    real, calls = os.replace, []
    def slow_replace(src, dst):
        real(src, dst)
        calls.append(dst)
        if len(calls) == 2:                  # half the set in place: let B try to commit now
            (marks / "a_paused").touch()
            while not (marks / "b_started").exists():
                time.sleep(0.01)
            time.sleep(2.0)
    os.replace = slow_replace
else:
    while not (marks / "a_paused").exists():
        time.sleep(0.01)
    (marks / "b_started").touch()
fileio.write_files({f"f{k}.txt": who * 3 for k in range(4)}, folder)
"""


def test_two_commands_writing_one_set_at_once_give_one_set_or_the_other(tmp_path):
    """A has renamed two of its four files when B commits all four: B waits for A's renames
    (a lock on the folder), so the folder ends as B's whole set, not B's first two files
    beside A's last two."""
    folder, marks = tmp_path / "out", tmp_path / "marks"
    folder.mkdir()
    marks.mkdir()
    for k in range(4):
        (folder / f"f{k}.txt").write_text("old")
    script = tmp_path / "writer.py"
    script.write_text(_WRITER)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    a = subprocess.Popen([sys.executable, str(script), str(folder), "A", str(marks)], env=env)
    b = subprocess.Popen([sys.executable, str(script), str(folder), "B", str(marks)], env=env)
    assert a.wait(timeout=60) == 0 and b.wait(timeout=60) == 0
    contents = [(folder / f"f{k}.txt").read_text() for k in range(4)]
    assert contents in (["AAA"] * 4, ["BBB"] * 4), contents
    assert sorted(p.name for p in folder.iterdir()) == [f"f{k}.txt" for k in range(4)]


@pytest.mark.skipif(not hasattr(os, "chown") or os.geteuid() != 0, reason="needs root to make another user's file")
def test_a_replaced_setuid_file_keeps_its_owner_or_loses_the_bit(tmp_path, monkeypatch):
    """As root, replacing uid 1234's 4755 file kept the mode but made the file root's: a
    setuid-root file.  Now the owner is kept where it can be, else the set-ID bits go."""
    target = tmp_path / "tool"
    target.write_text("old")
    os.chown(target, 1234, 1235)
    os.chmod(target, 0o6755)
    write_text(target, "new")
    st = os.stat(target)
    assert (st.st_uid, st.st_gid, stat.S_IMODE(st.st_mode)) == (1234, 1235, 0o6755)

    def refused(*args):
        raise PermissionError(errno.EPERM, "Operation not permitted")
    monkeypatch.setattr(os, "chown", refused)       # as a user who may not give files away
    write_text(target, "newer")
    st = os.stat(target)
    assert target.read_text() == "newer" and st.st_uid == 0
    assert stat.S_IMODE(st.st_mode) == 0o755
