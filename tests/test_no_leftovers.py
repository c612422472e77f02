"""Nothing is left in the temporary folder: the parts that create extractions, worker folders and
temporary files run in a child process whose ``TMPDIR`` is a fresh folder, which must be empty once
the child has exited (a normal exit, an exit after a failed run, an exit with instances still live).

Before this was fixed, a ``make test`` run left about 2,000 FMU extractions (1.5 GB) and, per sweep
worker, a ``bscosim_worker_*`` folder with two more extractions and a ``dask-scratch-space``.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

EXTRACTIONS = """
    import gc
    from fmpy.fmi1 import FMICallException
    from ballscrew_cosim.cosim.fmi.fmu import FmuFile
    from tests.fmi_helpers import initialized

    with FmuFile(PLANT) as closed:                      # closed after its instance is freed
        initialized(closed, "closed").free()
    dropped = FmuFile(PLANT)                            # never closed: removed when collected
    del dropped
    gc.collect()
    failing = FmuFile(PLANT)                            # an instance freed after a refused step
    instance = initialized(failing, "failing")
    try:
        instance.slave.setReal([instance.vr("torque")], [float("nan")])
        instance.slave.doStep(0.0, 1e-3)
    except FMICallException:
        pass
    else:
        raise SystemExit("the step with a NaN torque was not refused")
    instance.free()
    try:                                                # an exception inside the with block
        with FmuFile(PLANT) as raising:
            initialized(raising, "raising")
            raise RuntimeError("failure inside the block")
    except RuntimeError:
        pass
    live = FmuFile(PLANT)                               # still live at exit: removed at exit
    kept = initialized(live, "live")
    kept.slave.doStep(0.0, 1e-3)
    print("ok")
"""

BUILD = """
    from ballscrew_cosim.fmu_build.build import build_all
    build_all(OUT / "dist")
    print("ok")
"""


def _python(script: str, **names) -> list[str]:
    """``python -c script`` with ``names`` (paths) defined first."""
    prelude = "from pathlib import Path\n" + "".join(f"{k} = Path({str(v)!r})\n" for k, v in names.items())
    return [sys.executable, "-c", prelude + textwrap.dedent(script)]


def _ballscrew(*args: str) -> list[str]:
    return [sys.executable, "-m", "ballscrew_cosim.cosim", *args]


def _commands(part: str, fmu_dir: Path, out: Path) -> list[tuple[list[str], int]]:
    """The child processes of ``part``, each with its expected exit status."""
    fmus = ["--plant", str(fmu_dir / "BallScrewPlant.fmu"),
            "--controller-fmu", str(fmu_dir / "BallScrewController.fmu")]
    short = ["--stop-time", "0.05", "--step", "1e-3"]
    return {
        "extractions": [(_python(EXTRACTIONS, PLANT=fmu_dir / "BallScrewPlant.fmu"), 0)],
        "build": [(_python(BUILD, OUT=out), 0)],
        "cli_run": [(_ballscrew("run", *short, "--out", str(out / "r.csv"), "--plot", str(out / "r.png"), *fmus), 0),
                    (_ballscrew("run", "--set", "controller.Kc=1e306", *short, "--out", str(out / "f.csv"), *fmus), 1)],
        "sweep_2_workers": [(_ballscrew("sweep", "--workers", "2", "--samples", "3", "--controller", "aff,pi",
                                        "--vary", "Kr=0.9:1.1", *short, "--out", str(out / "s.csv"),
                                        "--plot", str(out / "s.png"), *fmus), 0)],
    }[part]


@pytest.mark.parametrize("part", ["extractions", "build", "cli_run", "sweep_2_workers"])
def test_child_leaves_its_temporary_folder_empty(part, fmu_dir, tmp_path, child_env):
    folder = Path(child_env["TMPDIR"])
    out = tmp_path / "out"
    out.mkdir()
    for argv, status in _commands(part, fmu_dir, out):
        run = subprocess.run(argv, capture_output=True, text=True, timeout=300, env=child_env, cwd=ROOT)
        assert run.returncode == status, (run.returncode, run.stderr[-2000:])
    left = sorted(p.name for p in folder.iterdir())
    assert left == [], f"{part} left {len(left)} entries in its TMPDIR: {left[:10]}"


def test_a_closed_pythonfmu_extraction_leaves_nothing_on_sys_path(plant_fmu):
    """pythonfmu's wrapper puts the FMU's ``resources`` folder first on ``sys.path`` at instantiation
    and never takes it out: after the extraction was removed, every import searched the deleted folder
    first (and while it existed, ``import pythonfmu`` found the FMU's bundled copy). Closing the file
    takes its entries out."""
    from ballscrew_cosim.cosim.fmi.fmu import FmuFile
    from tests.fmi_helpers import initialized

    with FmuFile(plant_fmu) as fmu:
        initialized(fmu, "plant").free()
        inside = [p for p in sys.path if p.startswith(str(fmu.unzip_dir))]
        assert inside == [str(fmu.unzip_dir / "resources")], inside
    assert not any(p.startswith(str(fmu.unzip_dir)) for p in sys.path)
    assert not fmu.unzip_dir.exists()
