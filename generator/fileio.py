"""Writing one output file without leaving half of it behind.

A regular file (or one reached through a symbolic link) is written to a
temporary file in its folder and renamed into place: a failure leaves the old
file as it was.  The new file gets the mode of the file it replaces, or the
default mode under the user's umask, as ``open`` would give it.  A path that
is not a regular file (``/dev/null``, ``/dev/stdout``, a named pipe) is written
to directly: renaming over it would replace the device.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from generator.errors import SpacegenError


def refuse_inputs(path: str | Path, inputs: Iterable[str | Path | None]) -> None:
    """A SpacegenError when ``path`` is one of the existing files ``inputs`` (also through
    a link): an output must never overwrite what the command reads."""
    for inp in inputs:
        if inp is None:
            continue
        with contextlib.suppress(OSError, ValueError):
            if os.path.samefile(path, inp):
                raise SpacegenError(f"{path}: is the input {inp}; write the output to another file")


@contextlib.contextmanager
def atomic_open(path: str | Path, what: str = "the output",
                inputs: Iterable[str | Path | None] = ()) -> Iterator[IO[str]]:
    """A text handle (UTF-8, ``\\n`` line ends) whose content replaces ``path`` when the
    block ends without an exception; OSErrors become a SpacegenError naming ``path``.
    ``path`` may not be one of ``inputs`` (:func:`refuse_inputs`)."""
    path = Path(path)
    refuse_inputs(path, inputs)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        st = None
    except OSError as err:
        raise SpacegenError(f"{path}: cannot write {what}: {err.strerror}") from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise SpacegenError(f"{path}: is a folder; give a file name for {what}")
    if st is not None and not stat.S_ISREG(st.st_mode):
        try:
            with open(path, "w", encoding="utf-8", newline="\n") as fh:
                yield fh
        except BrokenPipeError:
            raise                  # a pipe closed by its reader: the command line stops quietly
        except OSError as err:
            raise SpacegenError(f"{path}: cannot write {what}: {err.strerror}") from None
        return
    target = Path(os.path.realpath(path))
    folder = target.parent
    if not folder.is_dir():
        raise SpacegenError(f"{path}: the folder {folder} does not exist")
    tmp = folder / f".{target.name}.{secrets.token_hex(4)}.partial"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as err:
        raise SpacegenError(f"{path}: cannot write {what} in {folder}: {err.strerror}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            yield fh
        if st is not None:
            os.chmod(tmp, stat.S_IMODE(st.st_mode))
        os.replace(tmp, target)
    except OSError as err:
        raise SpacegenError(f"{path}: cannot write {what}: {err.strerror}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def write_text(path: str | Path, text: str, what: str = "the output",
               inputs: Iterable[str | Path | None] = ()) -> None:
    """Write ``text`` to ``path`` as :func:`atomic_open` does."""
    with atomic_open(path, what, inputs) as fh:
        fh.write(text)


def write_bytes(path: str | Path, data: bytes, what: str = "the output",
                inputs: Iterable[str | Path | None] = ()) -> None:
    """Write ``data`` to ``path`` as :func:`atomic_open` does (through its binary buffer)."""
    with atomic_open(path, what, inputs) as fh:
        fh.flush()
        fh.buffer.write(data)


PLOT_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")
"""File types that --plot writes (matplotlib's, chosen by the suffix)."""


def check_output(path: str | Path, what: str, formats: tuple[str, ...] | None = None,
                 make_folders: bool = True) -> Path:
    """``path`` if a file can be written there (its folder exists, or can be made when
    ``make_folders``; it is not a folder; its suffix is one of ``formats``), else a
    SpacegenError; writes nothing."""
    path = Path(path)
    if path.is_dir():
        raise SpacegenError(f"{path}: is a folder; give a file name for {what}")
    if formats is not None and path.suffix.lower().lstrip(".") not in formats:
        raise SpacegenError(f"{path}: {what} must end with one of .{', .'.join(formats)}")
    if not make_folders and not path.resolve().parent.is_dir():
        raise SpacegenError(f"{path}: {what}: the folder {path.resolve().parent} does not exist"
                            " (this command does not create folders)")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK):
        raise SpacegenError(f"{path}: cannot write {what} in {folder}")
    return path


def check_outputs(outputs, inputs, make_folders: bool = True) -> None:
    """Every output ``(option, path or None, what, formats)`` passes :func:`check_output`,
    names no input ``(option, path)`` and no other output; writes nothing."""
    taken = {Path(path).resolve(): f"the input {opt}" for opt, path in inputs}
    for opt, path, what, formats in outputs:
        if path is None:
            continue
        if not str(path).strip():
            raise SpacegenError(f"{opt}: an empty file name")
        check_output(path, f"{what} ({opt})", formats, make_folders)
        key = Path(path).resolve()
        if key in taken:
            raise SpacegenError(f"{path}: {opt} names the same file as {taken[key]}")
        taken[key] = f"the output {opt}"


def write_files(files: dict[str, str | bytes], outdir: Path, inputs=()) -> list[Path]:
    """Write every file to a temporary name first, then rename them into place.

    Nothing in ``outdir`` changes unless all files were written; no file may be one of
    ``inputs`` (the model file).
    """
    if outdir.exists() and not outdir.is_dir():
        raise SpacegenError(f"{outdir}: exists and is not a folder")
    for name in files:
        if (outdir / name).is_dir():
            raise SpacegenError(f"{outdir / name}: is a folder; nothing was written")
        refuse_inputs(outdir / name, inputs)
    outdir.mkdir(parents=True, exist_ok=True)
    tmpdir = Path(tempfile.mkdtemp(prefix=".spacegen-", dir=outdir))
    written = []
    try:
        staged = []
        for name, data in files.items():
            tmp = tmpdir / name
            if isinstance(data, bytes):
                tmp.write_bytes(data)
            else:
                with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
                    fh.write(data)
            staged.append((tmp, outdir / name))
        for tmp, final in staged:
            os.replace(tmp, final)
            written.append(final)
    finally:
        for leftover in tmpdir.iterdir() if tmpdir.exists() else ():
            leftover.unlink()
        if tmpdir.exists():
            tmpdir.rmdir()
    return written
