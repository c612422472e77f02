"""The subprocess protocol: every third-party importer runs in a fresh interpreter of its own.

pythonfmu FMUs share one interpreter per process, and libcosim and fmpy's simulators load their own
copies of the FMUs: in a subprocess a crash is a failed check, and the FMU instances of the calling
process are not touched. A worker is a module-level function of this package that takes a JSON spec
and returns named arrays; :func:`run_worker` writes the spec, runs
``python -m ballscrew_cosim.cosim.studies.interop --worker MODULE:FUNCTION SPEC OUT`` and reads ``OUT`` (an
``.npz`` file) back.
"""
from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import InteropError

WORKER_TIMEOUT = 300.0  # [s]

Worker = Callable[[dict], dict]


def run_worker(worker: Worker, spec: dict, timeout: float = WORKER_TIMEOUT) -> dict[str, np.ndarray]:
    """Run ``worker(spec)`` in a fresh interpreter; return its arrays. A crash, a non-zero exit or no
    result within ``timeout`` [s] raises :class:`InteropError` with the exit status and the end of its
    stderr.

    The worker's folder (spec, result) is also its working directory (so the paths in ``spec`` must
    be absolute) and holds its ``TMPDIR``:
    whatever the importer extracts or writes there is removed with the folder, also after a crash or
    a timeout, when the importer had no chance to clean up after itself."""
    target = f"{worker.__module__}:{worker.__name__}"
    with tempfile.TemporaryDirectory(prefix="interop_worker_") as tmp:
        folder = Path(tmp)
        spec_path, out_path, scratch = folder / "spec.json", folder / "out.npz", folder / "tmp"
        spec_path.write_text(json.dumps(spec))
        scratch.mkdir()
        try:
            run = subprocess.run([sys.executable, "-m", __package__, "--worker", target, str(spec_path),
                                  str(out_path)], capture_output=True, text=True, timeout=timeout, cwd=tmp,
                                 env=os.environ | {"TMPDIR": str(scratch)})
        except subprocess.TimeoutExpired:
            raise InteropError(f"worker {target}: no result within {timeout:.0f} s") from None
        if run.returncode != 0 or not out_path.exists():
            tail = "\n".join((run.stderr or run.stdout).strip().splitlines()[-15:])
            raise InteropError(f"worker {target} exited with status {run.returncode}:\n{tail}")
        with np.load(out_path, allow_pickle=False) as data:
            return {key: data[key] for key in data.files}


def worker_main(target: str, spec_path: str, out_path: str) -> int:
    """The subprocess side: run ``target`` (``MODULE:FUNCTION``, a module of this package) on the spec
    in ``spec_path`` and save its arrays to ``out_path``."""
    module, _, name = target.partition(":")
    if module.rpartition(".")[0] != __package__:
        raise InteropError(f"worker {target!r}: not a module of {__package__}")
    worker: Worker = getattr(importlib.import_module(module), name)
    np.savez(out_path, **worker(json.loads(Path(spec_path).read_text())))
    return 0
