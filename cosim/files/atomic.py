"""Output files written whole or not at all: a reader, a concurrent writer of the same target or an
interrupted write never sees a partial file (two runs writing one CSV used to interleave their rows).

A write that the machine refuses (a full disk, a file-size limit, no memory left) is a
:class:`WriteError`: one line naming the file and the operating system's reason, the previous file
kept and no temporary file left; an environment failure, neither bad input nor a bug.
"""
from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from . import leftovers


class WriteError(OSError):
    """An output file could not be written (``path``, the reason; :func:`replacing` kept the old one)."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"cannot write {path}: {reason}")
        self.filename, self.reason = str(path), reason

    def __str__(self) -> str:
        return str(self.args[0])


@contextmanager
def replacing(target: Path) -> Iterator[Path]:
    """A temporary path in ``target``'s folder (created if needed), moved onto ``target`` with
    ``os.replace`` (atomic on one file system) if the block succeeds and removed if it raises
    (``KeyboardInterrupt`` included). The temporary name keeps the target's extension, so that writers
    choosing the format by extension (matplotlib) still do. An ``OSError`` or ``MemoryError`` of the
    block or of the move is a :class:`WriteError` naming ``target``. A ``target`` that is a symbolic link
    is written through: the file it points to is replaced and the link kept (replacing the link
    itself turned it into a plain file, the linked file left as it was)."""
    target = Path(target)
    if target.is_symlink():
        target = Path(os.path.realpath(target))
    with _refused_write(target):
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = _new_file(target)
    leftovers.register(temporary)  # removed also if a second signal ends the process during the write
    try:
        with _refused_write(target):
            yield temporary
            os.replace(temporary, target)
    finally:
        temporary.unlink(missing_ok=True)
        leftovers.unregister(temporary)


def _new_file(target: Path) -> Path:
    """A new empty file beside ``target``, of mode 0666 & ~umask (``mkstemp``'s 0600 would end up on
    the target)."""
    while True:
        temporary = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp{target.suffix}"
        try:
            os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return temporary
        except FileExistsError:
            continue


@contextmanager
def _refused_write(target: Path) -> Iterator[None]:
    try:
        yield
    except WriteError:
        raise
    except MemoryError as exc:  # pyarrow's ArrowMemoryError included
        raise WriteError(target, f"out of memory ({str(exc).splitlines()[0] if str(exc) else 'MemoryError'}); "
                                 f"{_kept(target)}") from exc
    except OSError as exc:
        reason = f"{os.strerror(exc.errno)} (errno {exc.errno})" if exc.errno else str(exc).splitlines()[0]
        raise WriteError(target, f"{reason}; {_kept(target)}") from exc


def _kept(target: Path) -> str:
    return "the previous file is kept" if target.exists() else "nothing was written"


@contextmanager
def after_written(path: Path) -> Iterator[None]:
    """A :class:`WriteError` of the block says that ``path`` (written before it) was written: a failed
    plot does not hide the results."""
    try:
        yield
    except WriteError as exc:
        raise WriteError(Path(exc.filename), f"{exc.reason} (the results were written to {path})") from exc
