"""The built FMUs as the runtime sees them: each checked against ``manifest.json``, the record that
``ballscrew build`` writes beside them (project version, source fingerprint and, per FMU, file name,
model identifier, GUID and the sha256 of the archive).

The check needs no build machinery, no pythonfmu and no hashing of sources: it reads the manifest and
hashes the FMU archive itself. An FMU is refused, in one line, when the manifest is missing or
unreadable, when it was written by another project version, when the archive is not byte for byte the
one recorded (a tampered or damaged FMU with the recorded GUID can crash pythonfmu's binary in the host
or run garbage), or when its model identifier or GUID is not the one recorded (a stale or foreign FMU).
"""
from __future__ import annotations

import hashlib
import json
from importlib import metadata
from pathlib import Path

from ...model.system import PROJECT
from ..fmi.errors import FmuError
from ..fmi.fmu import FmuFile

MANIFEST = "manifest.json"  # written by fmu_build.build.write_manifest
ENTRY_KEYS = ("file", "model_identifier", "guid", "sha256")  # the ones checked here (see fmu_build.build)
MAX_MANIFEST_BYTES = 64 * 1024  # a few hundred bytes per FMU; anything larger is not ours
_REBUILD = "stale FMU? run `ballscrew build`"


def read_manifest(folder: Path) -> dict:
    """The validated manifest of ``folder`` (``FmuError`` naming the file and the problem)."""
    path = Path(folder) / MANIFEST
    try:
        with path.open("rb") as f:
            data = f.read(MAX_MANIFEST_BYTES + 1)
    except FileNotFoundError:
        raise FmuError(f"{path} does not exist: the FMUs beside it were not built by `ballscrew build` "
                       "(run `ballscrew build`)") from None
    except OSError as exc:
        raise FmuError(f"{path}: cannot be read ({exc.strerror})") from None
    if len(data) > MAX_MANIFEST_BYTES:
        raise FmuError(f"{path}: larger than {MAX_MANIFEST_BYTES} bytes, not a build manifest")
    try:
        manifest = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise FmuError(f"{path}: not valid JSON ({exc}); run `ballscrew build`") from None
    if not (isinstance(manifest, dict) and manifest.get("project") == PROJECT
            and isinstance(manifest.get("version"), str) and isinstance(manifest.get("fmus"), dict)
            and all(isinstance(e, dict) and all(isinstance(e.get(k), str) for k in ENTRY_KEYS)
                    for e in manifest["fmus"].values())):
        raise FmuError(f"{path}: not a {PROJECT} build manifest (run `ballscrew build`)")
    version = metadata.version(PROJECT)
    if manifest["version"] != version:
        raise FmuError(f"{path}: written by {PROJECT} {manifest['version']}, this is {version} ({_REBUILD})")
    return manifest


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def load_fmu(path: Path, which: str) -> FmuFile:
    """The FMU file ``which`` (``plant`` or ``controller``), refused if it is missing or corrupted, or
    if it is not the build recorded in the manifest beside it."""
    fmu = FmuFile(path)
    try:
        manifest = read_manifest(fmu.path.parent)
        entry = manifest["fmus"].get(which)
        if entry is None:
            raise FmuError(f"{fmu.path.parent / MANIFEST} records no {which} FMU (known: "
                           f"{', '.join(sorted(manifest['fmus'])) or 'none'}; {_REBUILD})")
        if fmu.model_identifier != entry["model_identifier"]:
            raise FmuError(f"{fmu.path}: model identifier {fmu.model_identifier} differs from "
                           f"{entry['model_identifier']}, the {which} FMU of {fmu.path.parent / MANIFEST}")
        digest = _sha256(fmu.path)
        if digest != entry["sha256"]:
            # a rebuilt, tampered or damaged archive with the recorded GUID (a missing resource or a
            # changed modelDescription crashes pythonfmu's binary or runs garbage): refused before any
            # instance is made
            raise FmuError(f"{fmu.path}: the archive differs from the {which} FMU recorded in "
                           f"{fmu.path.parent / MANIFEST} (sha256 {digest[:16]}..., recorded "
                           f"{entry['sha256'][:16]}...; {_REBUILD})")
        if fmu.guid != entry["guid"]:
            raise FmuError(f"{fmu.path}: GUID {fmu.guid} differs from {entry['guid']}, the GUID of the "
                           f"{entry['model_identifier']} in {fmu.path.parent / MANIFEST} ({_REBUILD})")
    except BaseException:
        fmu.close()
        raise
    return fmu
