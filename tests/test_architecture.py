"""The architecture as tests: one import namespace, layers by folder that point one way, no cycle.

A module's layer is the folder it lives in (README, "Layout"), so a new file lands in a layer, never
in one by default. Every ``import`` statement counts, also those inside functions (a lazy import is
still an arrow). May import (besides its own folder):

* ``model``: the standard library only (bundled into the FMUs); ``model.system`` is the neutral
  description of the closed loop on top of the rest of ``model``;
* ``fmu_build``: ``model`` (the slaves and the build; never ``cosim``);
* ``cosim/files``: nothing of the project (tables and atomic writes);
* ``cosim/fmi``: ``files`` and ``model`` (the general FMI master; nothing of the ball-screw loop);
* ``cosim/loop``: ``fmi``, ``files``, ``model`` (the ball-screw closed loop on the master);
* ``cosim/studies``: ``loop``, ``fmi``, ``files``, ``model``;
* ``cosim/cli`` and ``cosim/__main__``: every ``cosim`` layer and ``model``;
* ``cosim`` (the package's ``__init__``, its public API): ``fmi``, ``files``, ``loop`` and ``model``
  (never ``studies`` or ``cli``: ``import ballscrew_cosim.cosim`` loads no study and no parser).

``cosim`` and ``fmu_build`` never import each other (a co-simulation never loads the build machinery;
``ballscrew build`` runs the build as a child process), and a private ``_name`` is never imported from
another module.
"""
from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "ballscrew_cosim"
FOLDERS = ("model", "fmu_build", "cosim")

#: layer -> the layers it may import besides itself
ALLOWED = {
    "model": set(),
    "model.system": {"model"},
    "fmu_build": {"model", "model.system"},
    "cosim.files": set(),
    "cosim.fmi": {"cosim.files", "model", "model.system"},
    "cosim.loop": {"cosim.fmi", "cosim.files", "model", "model.system"},
    "cosim.studies": {"cosim.loop", "cosim.fmi", "cosim.files", "model", "model.system"},
    "cosim.cli": {"cosim.studies", "cosim.loop", "cosim.fmi", "cosim.files", "cosim", "model", "model.system"},
    "cosim": {"cosim.fmi", "cosim.files", "cosim.loop", "model", "model.system"},  # the __init__: the public API
}


def _modules() -> dict[str, Path]:
    """``model.plant`` -> its file, for every module of the three folders (``__init__`` as the package)."""
    out = {}
    for folder in FOLDERS:
        for path in (ROOT / folder).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The project modules ``name`` imports (relative imports resolved; ``from X import y`` counts as
    an import of ``X.y`` when that is a module, else of ``X``)."""
    is_package = path.name == "__init__.py"
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[:max(len(base) - (node.level - 1), 0)]  # [] is the ballscrew_cosim namespace
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}".removeprefix(PACKAGE + ".") in MODULES
                       else module for a in node.names]
        else:
            continue
        for target in targets:
            target = target.removeprefix(PACKAGE + ".")
            if target.split(".")[0] in FOLDERS:
                assert target in MODULES, f"{name} imports {target}, which does not exist"
                out.add(target)
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(name: str) -> str:
    """The folder layer of module ``name`` (``cosim.__main__`` belongs to the command line)."""
    if name == "model.system":
        return name
    if name == "cosim.__main__":
        return "cosim.cli"
    parts = name.split(".")
    if parts[0] == "cosim" and len(parts) > 1 and f"cosim.{parts[1]}" in ALLOWED:
        return f"cosim.{parts[1]}"
    if parts[0] == "cosim":
        assert name == "cosim", f"{name} lies in no layer folder of cosim/"
        return "cosim"
    return parts[0]


def test_no_generic_top_level_imports():
    """Inside the package every import of the project is relative or under ``ballscrew_cosim``."""
    bad = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").split(".")[0] in FOLDERS:
                bad.append(f"{name}: from {node.module} import ...")
            if isinstance(node, ast.Import) and any(a.name.split(".")[0] in FOLDERS for a in node.names):
                bad.append(f"{name}: import {', '.join(a.name for a in node.names)}")
    assert not bad, bad


def test_every_module_lies_in_a_layer_folder():
    """``cosim/`` holds only the layer folders and the package's ``__init__``/``__main__``."""
    loose = [name for name in MODULES if name.startswith("cosim.") and name.count(".") == 1
             and name != "cosim.__main__" and name not in ALLOWED]
    assert not loose, loose


def test_layers_point_one_way():
    upward = []
    for name, targets in GRAPH.items():
        layer = _layer(name)
        for target in targets:
            t_layer = _layer(target)
            if t_layer != layer and t_layer not in ALLOWED[layer]:
                upward.append(f"{name} ({layer}) -> {target} ({t_layer})")
    assert not upward, upward


def test_no_private_name_imported_across_modules():
    """``from .x import _y`` couples a module to another's internals: every shared name is public."""
    private = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith(PACKAGE)):
                private += [f"{name}: {a.name}" for a in node.names
                            if a.name.startswith("_") and not a.name.endswith("__")]
    assert not private, private


def test_no_import_cycle():
    state: dict[str, int] = {}  # 1 visiting, 2 done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for target in sorted(GRAPH[node]):
            if state.get(target) == 1:
                return path[path.index(target):] + [target]
            if target not in state:
                cycle = visit(target)
                if cycle:
                    return cycle
        path.pop()
        state[node] = 2
        return None

    for name in sorted(GRAPH):
        if name not in state:
            cycle = visit(name)
            assert cycle is None, " -> ".join(cycle)


def test_model_is_standard_library_only():
    stdlib = sys.stdlib_module_names
    for name, path in MODULES.items():
        if not name.startswith("model"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                roots = [a.name.split(".")[0] for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                roots = [(node.module or "").split(".")[0]]
            else:
                continue
            assert all(r in stdlib or r == "__future__" for r in roots), f"{name} imports {roots}"


def test_script_beside_own_model_cosim_and_fmu_build_modules(tmp_path, fmu_dir):
    """A user's folder with its own ``model.py``, ``cosim.py`` and ``fmu_build.py`` (common names):
    the package's API and command line still work from there, and the user's modules stay theirs."""
    for name in ("model", "cosim", "fmu_build"):
        (tmp_path / f"{name}.py").write_text(f"OWNER = 'user {name}'\n")
    script = textwrap.dedent(f"""
        import model, cosim, fmu_build
        from ballscrew_cosim.cosim.loop.scenario import Scenario, run_scenario
        from ballscrew_cosim.cosim.fmi.fmu import FmuFile
        with FmuFile({str(fmu_dir / 'BallScrewPlant.fmu')!r}) as plant, \\
                FmuFile({str(fmu_dir / 'BallScrewController.fmu')!r}) as controller:
            rows, result = run_scenario(Scenario(amplitude=25e-9, stop_time=0.01, step=1e-3), plant, controller)
        assert result.completed and len(rows["time"]) == 11, result
        assert (model.OWNER, cosim.OWNER, fmu_build.OWNER) == ("user model", "user cosim", "user fmu_build")
        print("ok")
    """)
    run = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr[-2000:]
    cli = subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim", "run", "--stop-time", "0.01", "--step", "1e-3",
                          "--plant", str(fmu_dir / "BallScrewPlant.fmu"),
                          "--controller-fmu", str(fmu_dir / "BallScrewController.fmu"), "--out", "r.csv"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert cli.returncode == 0, cli.stderr[-2000:]
    assert (tmp_path / "r.csv").is_file()


@pytest.mark.parametrize("generic", ["model", "cosim", "fmu_build"])
def test_no_generic_top_level_package_installed(generic, tmp_path):
    """Outside the repository, ``import model`` (etc.) finds nothing of this project."""
    run = subprocess.run([sys.executable, "-c", f"import {generic}"], cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode != 0 and "ModuleNotFoundError" in run.stderr, run.stdout + run.stderr


def test_every_folder_with_files_is_a_listed_package():
    """Each folder of ``model/``, ``cosim/`` and ``fmu_build/`` that holds files is in
    ``[tool.setuptools] packages``: setuptools warns "Package would be ignored" (a wall of text on every
    ``pip install -e .``) for a data folder with an importable name that is not listed (it did for
    ``cosim/schemas/ssp`` and again for the native FMUs' C folders), and such a folder's files would be
    missing from a wheel."""
    import tomllib

    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    top = {folder: package for package, folder in setuptools["package-dir"].items()}
    folders = {}
    for folder, package in top.items():
        for path in [ROOT / folder, *(ROOT / folder).rglob("*")]:
            if path.is_dir() and path.name != "__pycache__" and any(f.is_file() for f in path.iterdir()):
                folders[path] = ".".join([package, *path.relative_to(ROOT / folder).parts])
    assert len(folders) >= 15, folders
    unlisted = sorted(set(folders.values()) - set(setuptools["packages"]))
    assert not unlisted, unlisted
