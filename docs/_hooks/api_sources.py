"""MkDocs hook: a link tree that lets the API reference find the ``ballscrew_cosim`` namespace.

The package is installed editable with setuptools' import hook, and its folders (``model/``,
``cosim/``, ``fmu_build/``) are not named as its modules, so griffe (mkdocstrings' reader, which
reads the source statically) finds no ``ballscrew_cosim`` on ``sys.path``. Before the build this hook
makes a temporary folder holding ``ballscrew_cosim/{model,cosim,fmu_build}`` as links to the source
folders, the same tree ``make lint`` gives mypy, and hands it to mkdocstrings' Python handler as its
search path; the folder is removed when MkDocs shuts down.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from mkdocs.plugins import event_priority

PACKAGES = ("model", "cosim", "fmu_build")
_folders: list[str] = []


@event_priority(100)  # before mkdocstrings reads its handlers' options
def on_config(config):
    root = Path(config.config_file_path).resolve().parent
    folder = tempfile.mkdtemp(prefix="ballscrew_docs_api_")
    _folders.append(folder)
    namespace = Path(folder) / "ballscrew_cosim"
    namespace.mkdir()
    for name in PACKAGES:
        (namespace / name).symlink_to(root / name, target_is_directory=True)
    python = config.plugins["mkdocstrings"].config.handlers.setdefault("python", {})
    python["paths"] = [folder]
    return config


def on_shutdown():
    while _folders:
        shutil.rmtree(_folders.pop(), ignore_errors=True)
