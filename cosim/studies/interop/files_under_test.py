"""The files under test: both FMUs and ``BallScrewSystem.ssp``, built into a folder or taken from one, and
the native pair with its SSP from the folder's ``native/`` (the build writes them there)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ....model.system import COMPONENTS, CONTROLLER, MODEL_NAMES, PLANT, SSP_NAME
from ...loop.child_build import run_build
from . import InteropError

NATIVE = "native"  # the native FMUs' folder of the build (fmu_build.native_build.FOLDER)


@dataclass
class Artifacts:
    plant: Path
    controller: Path
    ssp: Path
    native: Artifacts | None = None  # the native pair and its SSP, if the folder has them


def build_artifacts(out_dir: Path) -> Artifacts:
    """Build both FMUs and the SSP into ``out_dir`` (a child process, :mod:`...loop.child_build`; it may
    write more files beside them: the files are taken by name)."""
    run_build(Path(out_dir))
    return dist_artifacts(Path(out_dir), Path(out_dir))


def dist_artifacts(dist: Path, scratch: Path) -> Artifacts:
    """The FMUs of ``dist`` and its SSP; an SSP missing there is built into ``scratch`` (from copies of
    the FMUs there, if it is another folder). A missing FMU raises :class:`InteropError` naming the file
    and the command that builds it."""
    fmus = {name: Path(dist) / f"{MODEL_NAMES[name]}.fmu" for name in COMPONENTS}
    for fmu in fmus.values():
        if not fmu.is_file():
            raise InteropError(f"{fmu} does not exist (ballscrew build --out {dist})")
    ssp = Path(dist) / SSP_NAME
    if not ssp.is_file():
        ssp = _ssp_beside_copies(fmus, Path(scratch))
    return Artifacts(fmus[PLANT], fmus[CONTROLLER], ssp, native_artifacts(Path(dist) / NATIVE))


def native_artifacts(folder: Path) -> Artifacts | None:
    """The native pair and its SSP in ``folder``, or None if any of the three is missing (its checks are
    then ``skip``)."""
    plant, controller = (folder / f"{MODEL_NAMES[name]}.fmu" for name in (PLANT, CONTROLLER))
    ssp = folder / SSP_NAME
    return Artifacts(plant, controller, ssp) if all(f.is_file() for f in (plant, controller, ssp)) else None


def _ssp_beside_copies(fmus: dict[str, Path], scratch: Path) -> Path:
    """The SSP of ``fmus`` built in ``scratch``: the build's ``--ssp-only`` reads the FMUs from its
    output folder, so they are copied there first (``dist`` is not written to)."""
    import shutil

    for fmu in fmus.values():
        if fmu.parent.resolve() != scratch.resolve():
            shutil.copyfile(fmu, scratch / fmu.name)
    (ssp,) = run_build(scratch, ssp_only=True)
    return ssp
