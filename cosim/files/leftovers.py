"""What a process ended at once must remove: the temporary folders (FMU and SSP extractions) and the
temporary files beside outputs being written. A second Ctrl-C or SIGTERM ends the process without
unwinding (:mod:`..fmi.interrupt`), so no ``finally`` runs: a write interrupted so left its
``.NAME.*.tmp`` file beside the output.
"""
from __future__ import annotations

import shutil
import threading
from pathlib import Path

_PATHS: set[Path] = set()
_LOCK = threading.Lock()


def register(path: Path) -> None:
    """Remove ``path`` (a file or a folder) if the process is ended at once, until :func:`unregister`."""
    with _LOCK:
        _PATHS.add(path)


def unregister(path: Path) -> None:
    with _LOCK:
        _PATHS.discard(path)


def remove_all() -> None:
    """Remove every registered path (what exists of it); for the thread that ends the process."""
    with _LOCK:
        paths = list(_PATHS)
    for path in paths:
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)
