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
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

from .errors import SpacegenError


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
                inputs: Iterable[str | Path | None] = (), binary: bool = False) -> Iterator[IO]:
    """A text handle (UTF-8, ``\\n`` line ends), or a binary one when ``binary``, whose
    content replaces ``path`` when the block ends without an exception; OSErrors become a
    SpacegenError naming ``path``.  ``path`` may not be one of ``inputs`` (:func:`refuse_inputs`)."""
    path = Path(path)
    kw = {} if binary else {"encoding": "utf-8", "newline": "\n"}
    mode = "wb" if binary else "w"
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
            with open(path, mode, **kw) as fh:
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
        with os.fdopen(fd, mode, **kw) as fh:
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
