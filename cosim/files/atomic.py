"""Output files written whole or not at all, and output paths checked before any work is done.

:func:`replacing` yields a temporary path beside the target; when the block ends normally the file is
moved onto the target with ``os.replace`` (atomic on one file system), otherwise it is removed. A
reader, a second run writing the same target or an interrupted write therefore never sees a partial
file: two concurrent ``ballscrew run --out same.csv`` used to interleave into one file of 380,420
rows (each run has 300,001) with a malformed row; now the last one to finish wins, complete.

:func:`check_file` and :func:`check_folder` refuse, in one line naming the path, an output that could
not be written (its folder cannot be created or is not writable, the path is a folder, or it is an
input of the same command), so that a bad ``--out`` fails before the simulation and not after it.
"""
from __future__ import annotations

import os
import secrets
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator


@contextmanager
def replacing(target: Path) -> Iterator[Path]:
    """A temporary path in ``target``'s folder (created if needed), moved onto ``target`` if the block
    succeeds and removed if it raises (``KeyboardInterrupt`` included). The temporary name keeps the
    target's extension, so that writers choosing the format by extension (matplotlib) still do."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    while True:  # created here with mode 0666 & ~umask (mkstemp's 0600 would end up on the target)
        temporary = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp{target.suffix}"
        try:
            os.close(os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:
            continue
    try:
        yield temporary
        os.replace(temporary, target)
    finally:
        temporary.unlink(missing_ok=True)


def check_file(path: Path, option: str, inputs: Iterable[Path] = (), suffixes: tuple[str, ...] = ()) -> None:
    """Refuse (``ValueError``, one line naming ``option`` and ``path``) an output file that cannot be
    written: an extension not in ``suffixes`` (if given), an existing folder, a folder that cannot be
    created or written, or one of ``inputs`` (which writing would destroy)."""
    text = str(path)
    path = Path(path)
    if suffixes and path.suffix not in suffixes:
        raise ValueError(f"{option} {text!r}: the extension must be {' or '.join(suffixes)}")
    if path.is_dir():
        raise ValueError(f"{option} {text!r}: is a folder, not a file")
    for other in inputs:
        if _same(path, Path(other)):
            raise ValueError(f"{option} {text!r}: is also an input or another output of this command "
                             f"({other}); writing it would destroy it")
    _check_writable_folder(path.parent, option, text)


def check_folder(path: Path, option: str) -> None:
    """Refuse (``ValueError``, one line) an output folder that is an existing file or that cannot be
    created or written."""
    text = str(path)
    if Path(path).exists() and not Path(path).is_dir():
        raise ValueError(f"{option} {text!r}: is a file, not a folder")
    _check_writable_folder(Path(path), option, text)


def _check_writable_folder(folder: Path, option: str, text: str) -> None:
    """``folder`` exists or can be created (its nearest existing ancestor is a folder) and a file can be
    created in it. Probed by creating a file, since ``os.access`` says yes to root even in ``/proc``."""
    existing = folder
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{option} {text!r}: {existing} is a file, so the folder {folder} cannot be created")
    try:
        fd, name = tempfile.mkstemp(prefix=".ballscrew_probe_", dir=existing)
    except OSError as exc:
        raise ValueError(f"{option} {text!r}: cannot write in {existing} ({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(name)


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b) or a.resolve() == b.resolve()
    except OSError:
        return False
