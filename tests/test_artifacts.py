"""The build manifest and the runtime check of an FMU against it (``cosim/loop/manifest.py``)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap

import pytest

from ballscrew_cosim.cosim.fmi.errors import FmuError
from ballscrew_cosim.cosim.loop.manifest import MANIFEST, load_fmu


def _copy(fmu_dir, dest, edit=None):
    """The plant FMU and the manifest copied to ``dest``, the manifest changed by ``edit``."""
    shutil.copy(fmu_dir / "BallScrewPlant.fmu", dest)
    manifest = json.loads((fmu_dir / MANIFEST).read_text())
    if edit is not None:
        edit(manifest)
    (dest / MANIFEST).write_text(json.dumps(manifest))
    return dest / "BallScrewPlant.fmu"


def test_manifest_records_every_fmu_built(fmu_dir):
    manifest = json.loads((fmu_dir / MANIFEST).read_text())
    assert manifest["project"] == "ballscrew-cosim" and len(manifest["source_fingerprint"]) == 64
    assert {name: entry["file"] for name, entry in manifest["fmus"].items()} == {
        "plant": "BallScrewPlant.fmu", "controller": "BallScrewController.fmu"}
    for which in ("plant", "controller"):
        with load_fmu(fmu_dir / manifest["fmus"][which]["file"], which) as fmu:
            assert fmu.guid == manifest["fmus"][which]["guid"]


def test_missing_manifest_refused(fmu_dir, tmp_path):
    shutil.copy(fmu_dir / "BallScrewPlant.fmu", tmp_path)
    with pytest.raises(FmuError, match=r"manifest.json does not exist: .* \(run `ballscrew build`\)$"):
        load_fmu(tmp_path / "BallScrewPlant.fmu", "plant")


@pytest.mark.parametrize("edit,needle", [
    (lambda m: m.update(version="0.0.1"), "written by ballscrew-cosim 0.0.1, this is "),
    (lambda m: m["fmus"]["plant"].update(guid="0"), "differs from 0, the GUID of the BallScrewPlant in"),
    (lambda m: m["fmus"].pop("plant"), "records no plant FMU (known: controller;"),
    (lambda m: m.update(project="other"), "not a ballscrew-cosim build manifest"),
])
def test_fmu_not_matching_the_manifest_refused(fmu_dir, tmp_path, edit, needle):
    with pytest.raises(FmuError) as info:
        load_fmu(_copy(fmu_dir, tmp_path, edit), "plant")
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_oversized_or_invalid_manifest_refused(fmu_dir, tmp_path):
    fmu = _copy(fmu_dir, tmp_path)
    (tmp_path / MANIFEST).write_text(" " * 70_000)
    with pytest.raises(FmuError, match="larger than 65536 bytes"):
        load_fmu(fmu, "plant")
    (tmp_path / MANIFEST).write_text("{")
    with pytest.raises(FmuError, match="not valid JSON"):
        load_fmu(fmu, "plant")


def test_run_imports_no_build_machinery(fmu_dir, tmp_path):
    """``ballscrew run`` checks the FMUs by reading the manifest: neither pythonfmu's builder nor the
    project's build module is imported by its code. (The FMUs' own bundled copy of pythonfmu, loaded
    from their extraction's ``resources/`` when they are instantiated, imports its ``builder`` from its
    ``__init__``: that one is part of the FMU, not of the runtime.)"""
    script = textwrap.dedent(f"""
        import sys
        from ballscrew_cosim.cosim.cli.main import main
        status = main(["run", "--stop-time", "0.01", "--out", {str(tmp_path / "r.csv")!r},
                       "--plant", {str(fmu_dir / "BallScrewPlant.fmu")!r},
                       "--controller-fmu", {str(fmu_dir / "BallScrewController.fmu")!r}])
        print("status", status)
        for name in ("pythonfmu.builder", "ballscrew_cosim.fmu_build.build"):
            if name in sys.modules:
                print("loaded", name, sys.modules[name].__file__)
    """)
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and "status 0" in run.stdout, run.stderr[-2000:]
    loaded = [line.split()[1:] for line in run.stdout.splitlines() if line.startswith("loaded ")]
    assert all(name == "pythonfmu.builder" and "/resources/pythonfmu/" in path for name, path in loaded), loaded


def _rezip(src, dest, change):
    """``src`` rewritten to ``dest`` with ``change(name, data)`` -> new data, or None to drop the entry."""
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = change(info.filename, zin.read(info))
            if data is not None:
                zout.writestr(info, data)


@pytest.mark.parametrize("change, what", [
    (lambda name, data: None if name == "resources/slavemodule.txt" else data, "without slavemodule.txt"),
    (lambda name, data: data.replace(b'name="theta"', b'name="theta_"') if name == "modelDescription.xml" else data,
     "a renamed variable"),
])
def test_tampered_fmu_with_the_recorded_guid_refused_before_instantiation(fmu_dir, tmp_path, change, what):
    """The GUID and the manifest kept, the archive changed: refused in one line, exit 2, no crash
    (without ``slavemodule.txt`` pythonfmu's binary segfaulted the host at instantiation, exit 139)."""
    shutil.copy(fmu_dir / MANIFEST, tmp_path)
    shutil.copy(fmu_dir / "BallScrewController.fmu", tmp_path)
    _rezip(fmu_dir / "BallScrewPlant.fmu", tmp_path / "BallScrewPlant.fmu", change)
    run = subprocess.run([sys.executable, "-m", "ballscrew_cosim.cosim", "run", "--stop-time", "0.01",
                          "--plant", str(tmp_path / "BallScrewPlant.fmu"),
                          "--controller-fmu", str(tmp_path / "BallScrewController.fmu"),
                          "--out", str(tmp_path / "r.csv")], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, (what, run.returncode, run.stderr[-1500:])
    line = run.stderr.strip()
    assert len(line.splitlines()) == 1 and "the archive differs from the plant FMU recorded in" in line, line
    assert not (tmp_path / "r.csv").exists()


def test_invalid_model_description_refused_in_one_line(fmu_dir, tmp_path):
    """fmpy's schema validation lists every problem on its own line (five for ``fmiVersion="3.0"``);
    the refusal is one line."""
    from ballscrew_cosim.cosim.fmi.fmu import FmuFile

    _rezip(fmu_dir / "BallScrewPlant.fmu", tmp_path / "p.fmu",
           lambda name, data: data.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"') if name == "modelDescription.xml"
           else data)
    with pytest.raises(FmuError) as info:
        FmuFile(tmp_path / "p.fmu")
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{tmp_path / 'p.fmu'}: not a valid FMU (") and len(message) < 500
