"""The build publishes its outputs whole and together (``fmu_build/staging.py``): the FMUs, the SSP and
``manifest.json`` get the umask's normal mode, a reader holding an old file keeps a whole archive, and
a build that fails or is interrupted part-way leaves the previous files and manifest as they were."""
from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import pytest

from ballscrew_cosim.fmu_build import build, native_build, ssp

OUTPUTS = ("BallScrewPlant.fmu", "BallScrewController.fmu", "BallScrewSystem.ssp", "manifest.json",
           "native/BallScrewPlant.fmu", "native/BallScrewController.fmu", "native/BallScrewSystem.ssp",
           "native/manifest.json")


@pytest.fixture
def umask():
    """``os.umask`` for one test: the process umask is restored afterwards."""
    previous = os.umask(0o022)
    yield os.umask
    os.umask(previous)


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (the native FMUs are in ``native/``) by its relative path."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _guid(fmu: Path) -> str:
    with zipfile.ZipFile(fmu) as z:
        text = z.read("modelDescription.xml").decode()
    start = text.index('guid="') + len('guid="')
    return text[start:text.index('"', start)]


def _assert_consistent(dist: Path) -> None:
    """Every FMU's GUID is its manifest entry's (in ``dist/`` and in ``dist/native/``)."""
    for folder in (dist, dist / "native"):
        manifest = json.loads((folder / "manifest.json").read_text())
        for entry in manifest["fmus"].values():
            assert _guid(folder / entry["file"]) == entry["guid"], entry


@pytest.mark.parametrize("mask,mode", [(0o022, 0o644), (0o002, 0o664)], ids=["umask-022", "umask-002"])
def test_outputs_get_the_umasks_normal_mode(tmp_path, umask, mask, mode):
    """The manifest was written with mode 0600 (NamedTemporaryFile), unreadable for another user."""
    umask(mask)
    build.build_all(tmp_path)
    assert {name: oct(os.stat(tmp_path / name).st_mode & 0o777) for name in OUTPUTS} == \
        {name: oct(mode) for name in OUTPUTS}
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == sorted(
        [*OUTPUTS, "native"])  # no stage folder left


def test_outputs_are_replaced_not_rewritten_in_place(tmp_path):
    """A reader that opened an output before a rebuild keeps the old, whole file (the FMUs and the SSP
    were rewritten in place: ``ZipFile(fmu, "w")`` and ``write_bytes`` on the target), for
    ``build_all`` and for ``build_ssp`` alone (``ballscrew ssp``)."""
    build.build_all(tmp_path)
    for rebuild, names in ((lambda: build.build_all(tmp_path), OUTPUTS),
                           (lambda: ssp.build_ssp(tmp_path, tmp_path / OUTPUTS[0], tmp_path / OUTPUTS[1]),
                            OUTPUTS[2:3])):
        handles = {name: open(tmp_path / name, "rb") for name in names}
        try:
            old = {name: os.fstat(f.fileno()).st_ino for name, f in handles.items()}
            rebuild()
            for name, f in handles.items():
                assert os.stat(tmp_path / name).st_ino != old[name], name
                if name.endswith((".fmu", ".ssp")):
                    assert zipfile.ZipFile(f).testzip() is None, name  # the old archive is still whole
        finally:
            for f in handles.values():
                f.close()


def _different_sources(monkeypatch) -> None:
    """Make the next build bundle one more file (and the native FMUs one more source), so its
    fingerprints and GUIDs differ from the last."""
    bundle = build.bundle
    monkeypatch.setattr(build, "bundle", lambda spec, version: {**bundle(spec, version), "changed.txt": b"new"})
    sources = native_build.NativeSpec.sources
    monkeypatch.setattr(native_build.NativeSpec, "sources", lambda spec: {**sources(spec), "changed.txt": b"new"})


def test_failed_build_of_the_second_fmu_leaves_dist_unchanged(tmp_path, monkeypatch):
    """The plant used to be replaced (new GUID) while manifest.json still held the old one."""
    build.build_all(tmp_path)
    before = _snapshot(tmp_path)
    _different_sources(monkeypatch)
    original = build._build

    def failing(spec, out_dir, version):
        if spec.module == "controller":
            raise RuntimeError("controller build failed")
        return original(spec, out_dir, version)

    monkeypatch.setattr(build, "_build", failing)
    with pytest.raises(RuntimeError, match="controller build failed"):
        build.build_all(tmp_path)
    assert _snapshot(tmp_path) == before
    _assert_consistent(tmp_path)


def test_interrupted_build_leaves_dist_unchanged(tmp_path, monkeypatch):
    """Ctrl-C while the SSP is written, after both new FMUs are built: nothing of the build is published."""
    build.build_all(tmp_path)
    before = _snapshot(tmp_path)
    _different_sources(monkeypatch)

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(ssp, "write_ssp", interrupted)
    with pytest.raises(KeyboardInterrupt):
        build.build_all(tmp_path)
    assert _snapshot(tmp_path) == before
    _assert_consistent(tmp_path)


def test_completed_rebuild_is_consistent(tmp_path, monkeypatch):
    """The control case of the two above: the same changed build, not interrupted, publishes new GUIDs
    and a manifest that names them."""
    build.build_all(tmp_path)
    old = json.loads((tmp_path / "manifest.json").read_text())
    old_native = json.loads((tmp_path / "native" / "manifest.json").read_text())
    _different_sources(monkeypatch)
    build.build_all(tmp_path)
    new = json.loads((tmp_path / "manifest.json").read_text())
    assert all(new["fmus"][n]["guid"] != old["fmus"][n]["guid"] for n in old["fmus"])
    assert json.loads((tmp_path / "native" / "manifest.json").read_text()) != old_native
    _assert_consistent(tmp_path)


def test_failed_native_compile_leaves_dist_unchanged(tmp_path, monkeypatch):
    """A native FMU that does not compile (after both pythonfmu FMUs and their SSP are staged): the
    compiler's ``BuildError`` and nothing of the build published."""
    build.build_all(tmp_path)
    before = _snapshot(tmp_path)
    _different_sources(monkeypatch)

    def failing(*args, **kwargs):
        raise native_build.BuildError("cc exited 1: model.c:1: error")

    monkeypatch.setattr(native_build, "compile_library", failing)
    with pytest.raises(native_build.BuildError, match="cc exited 1"):
        build.build_all(tmp_path)
    assert _snapshot(tmp_path) == before
    _assert_consistent(tmp_path)
