"""The files under test: both FMUs and ``BallScrewSystem.ssp``, built into a folder or taken from one."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ....fmu_build.ssp import COMPONENTS, SSP_NAME, build_ssp
from . import InteropError


@dataclass
class Artifacts:
    plant: Path
    controller: Path
    ssp: Path


def build_artifacts(out_dir: Path) -> Artifacts:
    """Build both FMUs and the SSP into ``out_dir`` (``build_all`` may write more files beside them;
    the artifacts are taken by name)."""
    from ....fmu_build.build import build_all

    build_all(Path(out_dir))
    return dist_artifacts(Path(out_dir), Path(out_dir))


def dist_artifacts(dist: Path, scratch: Path) -> Artifacts:
    """The FMUs of ``dist`` and its SSP; an SSP missing there is built into ``scratch``. A missing FMU
    raises :class:`InteropError` naming the file and the command that builds it."""
    fmus = {name: Path(dist) / f"{model}.fmu" for name, model in COMPONENTS}
    for fmu in fmus.values():
        if not fmu.is_file():
            raise InteropError(f"{fmu} does not exist (python -m ballscrew_cosim.fmu_build --out {dist})")
    ssp = Path(dist) / SSP_NAME
    if not ssp.is_file():
        ssp = build_ssp(Path(scratch), fmus["plant"], fmus["controller"])
    return Artifacts(fmus["plant"], fmus["controller"], ssp)
