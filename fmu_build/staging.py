"""Build outputs published whole and together: each file is written in a private stage folder inside
the output folder and moved onto its target with ``os.replace`` (atomic on one file system, which the
stage inside the output folder guarantees) only once every file of the build is complete.

Why: the build used to rewrite ``dist/*.fmu`` and the SSP in place (``ZipFile(fmu, "w")``,
``write_bytes``), so a concurrent run or a Ctrl-C saw a truncated archive, and a failed build of the
second FMU left the first one replaced while ``manifest.json`` still held the old GUID; and the
manifest, written through ``NamedTemporaryFile`` (mode 0600), could not be read by another user (CI, a
container). Files created in the stage by ``open`` get the umask's normal mode (0644 under umask 022),
which ``os.replace`` keeps.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def staged(out_dir: Path) -> Iterator[Path]:
    """A new private folder inside ``out_dir`` (created if needed), removed with whatever is left in it
    when the block ends, normally or not (``KeyboardInterrupt`` included)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".build_", dir=out_dir))
    try:
        yield stage
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def publish(stage: Path, out_dir: Path, names: Iterable[str]) -> list[Path]:
    """Move ``stage/<name>`` onto ``out_dir/<name>`` for each name, in the given order (the manifest
    last, so that it never names a GUID whose FMU is not in place yet); the targets."""
    targets = []
    for name in names:
        os.replace(Path(stage) / name, Path(out_dir) / name)
        targets.append(Path(out_dir) / name)
    return targets
