"""Output paths checked before any work is done, so that a bad output fails before a run and not
after it: each refusal is one ``ValueError`` line naming the caller's ``option`` and the path."""
from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path


def check_file(path: Path, option: str, inputs: Iterable[Path] = (), suffixes: tuple[str, ...] = ()) -> None:
    """Refuse an output file that cannot be written: an extension not in ``suffixes`` (if given), an
    existing folder, a folder that cannot be created or written, or one of ``inputs`` (which writing
    would destroy)."""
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
    """Refuse an output folder that is an existing file or that cannot be created or written."""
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
