"""Writing a command's output files: all of them, or none.

Every command writes its outputs through one :class:`OutputTransaction`
(``with transaction() as tx: tx.add(path, data)``).  Each output is written to a
temporary file in its target folder (``.NAME.XXXXXXXX.partial``, NAME cut short
where the whole would be too long a file name) and checked;
only when all of them are ready are they renamed into place.  If a rename
fails, the files already renamed get their old content back: each old file is
kept, as a hard link ``.NAME.XXXXXXXX.old``, until the transaction ends.  A
failure, or Ctrl-C (KeyboardInterrupt) while the outputs are being prepared or
renamed, therefore leaves every file as it was, and nothing temporary behind;
an error names the output's path, never a temporary one.

A regular file (or one reached through a symbolic link, which is written
through) gets the mode of the file it replaces, or the default mode under the
user's umask, as ``open`` would give it.  A write-protected old file is
refused, as ``rm`` asks before removing one.  A path that is not a regular
file (``/dev/null``, ``/dev/stdout``, a named pipe) is written to directly, once
every regular file is in place: renaming over it would replace the device.
``/dev/stdout``, ``/dev/stderr`` and ``/dev/fd/N`` are written to the descriptor
itself, in turn with the command's other output (a ``>> log`` keeps the log).
An output whose writing failed is never committed, even when the caller goes on.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import secrets
import shutil
import signal
import stat
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Union

from generator.errors import SpacegenError

try:
    import fcntl
except ImportError:     # not on Windows: there, two commands at once may mix their outputs
    fcntl = None

Data = Union[str, bytes, Callable[[IO[str]], None]]
"""What an output holds: text (written as UTF-8, ``\\n`` line ends), bytes, or a function
that writes the text to the handle it is given."""


def refuse_inputs(path: str | Path, inputs: Iterable[str | Path | None]) -> None:
    """A SpacegenError when ``path`` is one of the existing files ``inputs`` (also through
    a link): an output must never overwrite what the command reads."""
    for inp in inputs:
        if inp is None:
            continue
        with contextlib.suppress(OSError, ValueError):
            if os.path.samefile(path, inp):
                raise SpacegenError(f"{path}: is the input {inp}; write the output to another file")


class _FdWriter(io.BufferedIOBase):
    """An open file descriptor as a binary stream: every byte goes, whole, through
    ``os.write``.  Once released it swallows what it is given (the rest of a failed
    output), so that nothing reaches a descriptor number used again elsewhere."""

    def __init__(self, fd: int):
        super().__init__()
        self.fd: int | None = fd
        self.count = 0

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:
        view = memoryview(b).cast("B")
        n = len(view)
        if self.fd is None:
            return n
        while view:
            view = view[os.write(self.fd, view):]
        self.count += n
        return n

    def release(self) -> None:
        self.fd = None


def _text_handle(buffer: IO[bytes]) -> io.TextIOWrapper:
    # a file name that is not UTF-8 (surrogate escapes), quoted in a file's comment, is written
    # with '?' for its undecodable bytes: the file stays UTF-8, and the write does not fail
    return io.TextIOWrapper(buffer, encoding="utf-8", errors="replace", newline="\n")


@dataclass
class _Output:
    path: Path            # as given: what errors name
    target: Path          # the file that changes (a link resolved)
    what: str
    direct: bool          # a device or pipe: written at the end, in place
    mode: int | None      # the old file's permission bits; None when there is none
    owner: tuple[int, int] | None = None   # the old file's uid and gid
    tmp: Path | None = None
    backup: Path | None = None
    data: bytes = b""     # a direct output's content
    renamed: bool = False
    ready: bool = False   # staged whole: only then may it be committed


@contextlib.contextmanager
def _interrupts_held() -> Iterator[list]:
    """Inside the block, Ctrl-C (SIGINT) is noted in the yielded list instead of raised;
    outside the main thread there is nothing to hold."""
    caught: list = []
    old = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or old is None:
        yield caught
        return
    signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield caught
    finally:
        signal.signal(signal.SIGINT, old)


def _fsync(fd: int) -> None:
    """Make the data reach the disk (a full disk may only show here); file systems
    that cannot sync are let be."""
    try:
        os.fsync(fd)
    except OSError as err:
        if err.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
            raise


def _file_above(path: Path) -> Path:
    """The nearest folder of ``path`` that exists (a file, when a folder was expected)."""
    above = Path(os.path.abspath(path)).parent
    while not above.exists() and above != above.parent:
        above = above.parent
    return above


def _beside(target: Path, suffix: str) -> Path:
    """A new hidden name beside ``target``, ``.NAME.XXXXXXXX<suffix>``: NAME is cut short
    where the whole would be longer than the folder's longest file name (255 bytes on most
    file systems), so that every name that can be an output has a temporary beside it."""
    tag = f".{secrets.token_hex(4)}{suffix}"
    try:
        limit = os.pathconf(target.parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    name = target.name
    while name and len(os.fsencode(f".{name}{tag}")) > limit:
        name = name[:-1]
    return target.with_name(f".{name}{tag}")


def _standard_fd(path: Path) -> int | None:
    """The descriptor that ``/dev/stdout``, ``/dev/stderr``, ``/dev/fd/N`` or
    ``/proc/self/fd/N`` names: written to as it is (at its offset, appending when opened
    so), not reopened and truncated."""
    p = os.path.abspath(path)
    named = {"/dev/stdin": 0, "/dev/stdout": 1, "/dev/stderr": 2}
    if p in named:
        return named[p]
    for prefix in ("/dev/fd/", "/proc/self/fd/", f"/proc/{os.getpid()}/fd/"):
        rest = p[len(prefix):] if p.startswith(prefix) else ""
        if rest.isdigit() and rest.isascii():
            return int(rest)
    return None


def _is_device_path(path: Path) -> bool:
    """``/dev/stdout`` and its kind: written in place even when they lead to a regular file."""
    return Path(os.path.abspath(path)).parts[1:2] in (("dev",), ("proc",))


def _lock_folders(folders: Iterable[Path]) -> list[int]:
    """An exclusive ``flock`` on each of ``folders``, taken in one order (so two holders
    cannot wait on each other); the descriptors, whose closing releases them.  A folder that
    cannot be locked is skipped."""
    fds: list[int] = []
    if fcntl is None:
        return fds
    try:
        for folder in sorted({os.path.realpath(f) for f in folders}):
            try:
                fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
            except OSError:
                continue
            fds.append(fd)
            with contextlib.suppress(OSError):
                fcntl.flock(fd, fcntl.LOCK_EX)
    except BaseException:       # a Ctrl-C while waiting for another command's renames
        _unlock(fds)
        raise
    return fds


def _unlock(fds: list[int]) -> None:
    for fd in fds:
        with contextlib.suppress(OSError):
            os.close(fd)


class OutputTransaction:
    """The outputs of one command, written as a set.  Use :func:`transaction`."""

    def __init__(self, inputs: Iterable[str | Path | None] = ()):
        self.inputs = [i for i in inputs if i is not None]
        self.outputs: list[_Output] = []
        self._folders: list[Path] = []     # made by this transaction, outermost first
        self._kept: list[Path] = []        # backups that could not be put back: never removed
        self._failed: str | None = None    # the first output whose staging failed: no commit then
        self._closed = False

    # ------------------------------------------------------------------ staging

    def add(self, path: str | Path, data: Data, what: str = "the output",
            make_folders: bool = False) -> Path:
        """Write ``data`` to a temporary file beside ``path`` now; it replaces ``path`` at
        :meth:`commit`.  ``make_folders``: create missing folders (removed again if the
        transaction fails).  Returns ``path``."""
        with self.open(path, what, make_folders) as fh:
            if callable(data):
                data(fh)
            elif isinstance(data, bytes):
                fh.flush()
                fh.buffer.write(data)
            else:
                fh.write(data)
        return Path(path)

    @contextlib.contextmanager
    def open(self, path: str | Path, what: str = "the output",
             make_folders: bool = False) -> Iterator[io.TextIOWrapper]:
        """A text handle (UTF-8, ``\\n`` line ends; its ``buffer`` takes bytes) whose content
        is staged for ``path`` when the block ends without an exception."""
        if self._closed:
            raise RuntimeError("the output transaction is already closed")
        try:
            with self._stage(Path(path), what, make_folders) as fh:
                yield fh
        except BaseException:
            # the set is incomplete: even if the caller goes on, commit() refuses it
            if self._failed is None:
                self._failed = f"{path}: {what} was not written"
            raise

    @contextlib.contextmanager
    def _stage(self, path: Path, what: str, make_folders: bool) -> Iterator[io.TextIOWrapper]:
        out = self._plan(path, what, make_folders)
        if out.direct:
            buf = io.BytesIO()
            fh = _text_handle(buf)
            yield fh
            fh.flush()
            out.data = buf.getvalue()
            out.ready = True
            self.outputs.append(out)
            return
        self._make_folders(out)
        folder = out.target.parent
        out.tmp = _beside(out.target, ".partial")
        self.outputs.append(out)             # before the file exists: Ctrl-C cannot leak it
        try:
            fd = os.open(out.tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0), 0o666)
        except OSError as err:
            raise self._error(out, err, f"cannot write {what} in {folder}") from None
        raw = _FdWriter(fd)
        fh = _text_handle(raw)
        try:
            try:
                yield fh
                fh.flush()
                _fsync(fd)
                size = os.fstat(fd).st_size
            finally:
                raw.release()
                try:
                    fh.close()
                finally:
                    os.close(fd)        # close(2) may report a write error too (NFS)
        except OSError as err:
            raise self._error(out, err) from None
        if size != raw.count:
            raise SpacegenError(f"{out.path}: cannot write {what}: {size} of {raw.count} bytes"
                                " reached the disk; nothing was written")
        if out.mode is not None:
            try:
                os.chmod(out.tmp, self._kept_mode(out))
            except OSError as err:
                raise self._error(out, err) from None
        out.ready = True

    @staticmethod
    def _kept_mode(out: _Output) -> int:
        """The old file's mode for its replacement, and its owner where this process may give
        it (root): set-user-ID and set-group-ID bits only on a file of the old owner and
        group, so that replacing another user's setuid file never makes one of ours."""
        mode = out.mode
        if out.owner is None or not hasattr(os, "chown"):
            return mode
        st = os.stat(out.tmp)
        if (st.st_uid, st.st_gid) != out.owner:
            with contextlib.suppress(OSError):
                os.chown(out.tmp, *out.owner)
                st = os.stat(out.tmp)
        if st.st_uid != out.owner[0]:
            mode &= ~stat.S_ISUID
        if st.st_gid != out.owner[1]:
            mode &= ~stat.S_ISGID
        return mode

    def _plan(self, path: Path, what: str, make_folders: bool) -> _Output:
        """The checks that need no writing: the path is a file's, not an input, not given
        twice, and its folder exists (or may be made)."""
        if not str(path).strip():
            raise SpacegenError(f"an empty file name for {what}")
        refuse_inputs(path, self.inputs)
        try:
            st = os.stat(path)
        except FileNotFoundError:
            st = None
        except NotADirectoryError:
            raise SpacegenError(f"{path}: {_file_above(path)} is not a folder; nothing was written") from None
        except OSError as err:
            raise self._error(_Output(path, path, what, False, None), err) from None
        if st is not None and stat.S_ISDIR(st.st_mode):
            raise SpacegenError(f"{path}: is a folder; nothing was written")
        if st is not None and (not stat.S_ISREG(st.st_mode) or _is_device_path(path)):
            return _Output(path, path, what, True, None)
        target = Path(os.path.realpath(path))
        for other in self.outputs:
            if other.target == target:
                raise SpacegenError(f"{path}: is also {other.path}, given as another output")
        if st is not None:
            _refuse_protected(path, st)
        folder = target.parent
        if not folder.is_dir() and not make_folders:
            raise SpacegenError(f"{path}: the folder {folder} does not exist; nothing was written")
        return _Output(path, target, what, False, None if st is None else stat.S_IMODE(st.st_mode),
                       None if st is None else (st.st_uid, st.st_gid))

    def _make_folders(self, out: _Output) -> None:
        missing = []
        folder = out.target.parent
        while not folder.is_dir():
            missing.append(folder)
            folder = folder.parent
        for folder in reversed(missing):
            self._folders.append(folder)     # before it exists, as for the temporary files
            try:
                os.mkdir(folder)
            except FileExistsError:
                self._folders.pop()
                if not folder.is_dir():
                    raise SpacegenError(f"{out.path}: {folder} is not a folder; nothing was written") from None
            except OSError as err:
                self._folders.pop()
                raise self._error(out, err, f"cannot make the folder {folder} for {out.what}") from None

    @staticmethod
    def _error(out: _Output, err: OSError, doing: str | None = None) -> SpacegenError:
        reason = err.strerror or str(err)
        return SpacegenError(f"{out.path}: {doing or f'cannot write {out.what}'}: {reason}; nothing was written")

    # ------------------------------------------------------------------ commit

    def commit(self) -> list[Path]:
        """Rename every staged file into place, then write the direct outputs.  On any
        failure the renamed files get their old content back, and the error names the
        output that failed.  The renames and any undoing of them hold a lock on each target
        folder (``flock``), so two commands writing the same outputs at once give one set
        or the other, never a mix."""
        if self._closed:
            raise RuntimeError("the output transaction is already closed")
        try:
            locks = _lock_folders(out.target.parent for out in self.outputs if not out.direct)
        except BaseException:
            with _interrupts_held():
                self._clean(failed=True)
            raise
        try:
            try:
                unready = [out for out in self.outputs if not out.ready]
                if self._failed is not None or unready:
                    failed = self._failed or f"{unready[0].path}: {unready[0].what} was not written"
                    raise SpacegenError(f"{failed} (its writing failed); nothing was written")
                with _interrupts_held() as caught:
                    for out in self.outputs:
                        if not out.direct:
                            self._replace(out)
                    if caught:
                        raise KeyboardInterrupt
                for out in self.outputs:
                    if out.direct:
                        self._write_direct(out)
            except BaseException as exc:
                with _interrupts_held():
                    unrestored = self._roll_back()
                    unrestored += self._clean(failed=True)
                if unrestored:
                    how = "interrupted" if isinstance(exc, KeyboardInterrupt) else "stopped"
                    first = str(exc).removesuffix("; nothing was written") if isinstance(exc, SpacegenError) \
                        else f"writing the outputs was {how}"
                    raise SpacegenError(f"{first}; and " + "; ".join(unrestored)) from None
                raise
            with _interrupts_held():
                self._clean(failed=False)
            return [out.path for out in self.outputs]
        finally:
            _unlock(locks)

    def _replace(self, out: _Output) -> None:
        if out.mode is not None:
            out.backup = _beside(out.target, ".old")
            try:
                try:
                    os.link(out.target, out.backup)
                except OSError as err:
                    if err.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
                        raise
                    shutil.copy2(out.target, out.backup)
            except OSError as err:
                raise self._error(out, err, f"cannot keep the old {out.what} while replacing it") from None
        out.renamed = True          # before the rename: undoing a rename that did not happen is harmless
        try:
            os.replace(out.tmp, out.target)
        except OSError as err:
            out.renamed = False     # a rename that reports an error has changed nothing
            raise self._error(out, err) from None

    def _write_direct(self, out: _Output) -> None:
        std = _standard_fd(out.path)
        if std is not None:         # the command's own stdout: written in turn with its other lines
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            try:
                _FdWriter(std).write(out.data)
            except BrokenPipeError:
                raise
            except OSError as err:
                raise self._error(out, err) from None
            return
        try:
            fd = os.open(out.path, os.O_WRONLY | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0))
            try:
                _FdWriter(fd).write(out.data)
            finally:
                os.close(fd)
        except BrokenPipeError:
            raise               # a pipe closed by its reader: the command line stops quietly
        except OSError as err:
            raise self._error(out, err) from None

    def _roll_back(self) -> list[str]:
        """Put the old files back; what could not be, one item each."""
        unrestored = []
        for out in reversed(self.outputs):
            if not out.renamed:
                continue
            try:
                if out.backup is not None:
                    if out.backup.exists():
                        os.rename(out.backup, out.target)    # rename(2) replaces atomically
                elif out.tmp is not None and not out.tmp.exists():
                    os.unlink(out.target)                     # it was new
            except OSError as err:
                self._kept.append(out.backup)
                unrestored.append(f"{out.path} could not be restored ({err.strerror or err}): its old"
                                  f" content is kept in {out.backup}" if out.backup else
                                  f"{out.path} could not be removed ({err.strerror or err})")
            out.renamed = False
        return unrestored

    def _clean(self, failed: bool) -> list[str]:
        """Remove the temporary files (and, when ``failed``, the folders made); the ones
        that could not be removed, one item each: every one is tried."""
        self._closed = True
        left = []
        for out in self.outputs:
            for leftover in (out.tmp, out.backup):
                if leftover is not None and leftover not in self._kept:
                    try:
                        os.unlink(leftover)
                    except (FileNotFoundError, NotADirectoryError):
                        pass
                    except OSError as err:
                        if err.errno != errno.ENAMETOOLONG:       # then it was never made
                            left.append(f"the temporary file {leftover} could not be removed"
                                        f" ({err.strerror or err})")
        if failed:
            for folder in reversed(self._folders):
                with contextlib.suppress(OSError):
                    os.rmdir(folder)
        return left

    def abort(self) -> list[str]:
        """Remove every staged file (and the folders made for them); nothing changes.
        Returns the temporary files that could not be removed, one item each."""
        if self._closed:
            return []
        with _interrupts_held():
            return self._clean(failed=True)


@contextlib.contextmanager
def transaction(inputs: Iterable[str | Path | None] = ()) -> Iterator[OutputTransaction]:
    """An :class:`OutputTransaction` that commits when the block ends without an
    exception, and is aborted otherwise.  No output may be one of ``inputs``."""
    tx = OutputTransaction(inputs)
    try:
        yield tx
    except BaseException as exc:
        left = tx.abort()
        if left and isinstance(exc, SpacegenError):
            raise SpacegenError(f"{exc}; and " + "; ".join(left)) from None
        raise
    tx.commit()


@contextlib.contextmanager
def atomic_open(path: str | Path, what: str = "the output",
                inputs: Iterable[str | Path | None] = (), make_folders: bool = False,
                binary: bool = False) -> Iterator[IO]:
    """A text handle (a binary one when ``binary``) whose content replaces ``path`` when
    the block ends without an exception (a transaction of one output)."""
    with transaction(inputs) as tx, tx.open(path, what, make_folders) as fh:
        if binary:
            fh.flush()
            yield fh.buffer
        else:
            yield fh


def write_text(path: str | Path, text: str | bytes, what: str = "the output",
               inputs: Iterable[str | Path | None] = (), make_folders: bool = False) -> None:
    """Write ``text`` (or bytes) to ``path`` as a transaction of one output."""
    with transaction(inputs) as tx:
        tx.add(path, text, what, make_folders)


def write_bytes(path: str | Path, data: bytes, what: str = "the output",
                inputs: Iterable[str | Path | None] = ()) -> None:
    """Write ``data`` to ``path`` as :func:`atomic_open` does (through its binary buffer)."""
    with atomic_open(path, what, inputs) as fh:
        fh.flush()
        fh.buffer.write(data)


def _refuse_protected(path: Path, st: os.stat_result | None = None) -> None:
    """A SpacegenError when ``path`` is an existing regular file that may not be replaced
    (no write permission bit, or not writable by this user), as ``rm`` would ask."""
    if st is None:
        try:
            st = os.stat(path)
        except OSError:
            return
    if not stat.S_ISREG(st.st_mode) or _is_device_path(path):
        return
    if not st.st_mode & 0o222 or not os.access(os.path.realpath(path), os.W_OK):
        raise SpacegenError(f"{path}: is write-protected (mode {stat.S_IMODE(st.st_mode):04o});"
                            f" nothing was written (make it writable to replace it)")


def check_output(path: str | Path, what: str, formats: tuple[str, ...] | None = None) -> Path:
    """``path`` if a file can be written there (its folder exists or can be made; it is not
    a folder; its suffix is one of ``formats``), else a SpacegenError; writes nothing."""
    path = Path(path)
    if path.is_dir():
        raise SpacegenError(f"{path}: is a folder; give a file name for {what}")
    _refuse_protected(path)
    if formats is not None and path.suffix.lower().lstrip(".") not in formats:
        raise SpacegenError(f"{path}: {what} must end with one of .{', .'.join(formats)}")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise SpacegenError(f"{path}: cannot write {what} in {folder}")
    return path


def check_outputs(outputs, inputs) -> None:
    """Every output ``(option, path or None, what, formats)`` passes :func:`check_output`,
    names no input ``(option, path)`` and no other output; writes nothing."""
    taken = {Path(path).resolve(): f"the input {opt}" for opt, path in inputs}
    for opt, path, what, formats in outputs:
        if path is None:
            continue
        if not str(path).strip():
            raise SpacegenError(f"{opt}: an empty file name")
        check_output(path, f"{what} ({opt})", formats)
        key = Path(path).resolve()
        if key in taken:
            raise SpacegenError(f"{path}: {opt} names the same file as {taken[key]}")
        taken[key] = f"the output {opt}"


def write_files(files: dict[str, str | bytes], outdir: Path, inputs=()) -> list[Path]:
    """Write every file into ``outdir`` (made if missing) as one transaction: nothing in
    ``outdir`` changes unless all of them are written; no file may be one of ``inputs``."""
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise SpacegenError(f"{outdir}: exists and is not a folder; nothing was written")
    with transaction(inputs) as tx:
        for name, data in files.items():
            tx.add(outdir / name, data, make_folders=True)
    return [outdir / name for name in files]
