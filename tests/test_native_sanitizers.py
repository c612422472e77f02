"""Memory safety of the native FMUs (issue 20 item 5): each FMU's shipped sources, compiled together
with a hostile host (``tests/native_hostile_driver.c``) under AddressSanitizer (with LeakSanitizer) and
UndefinedBehaviorSanitizer, with warnings as errors, run every hostile parameter, input, call and state
case of the Python matrices, and 20,000 random states with a correct checksum: no report, exit 0.

A C driver rather than the FMU in this Python process: ASan in a Python host needs libasan preloaded.
"""
from __future__ import annotations

import math
import os
import subprocess
import zipfile
from pathlib import Path

import pytest

from ballscrew_cosim.model.params import PRESETS
from ballscrew_cosim.model.plant import Plant, PlantState

DRIVER = Path(__file__).resolve().parent / "native_hostile_driver.c"
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-g", "-O1")
WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off")


@pytest.mark.parametrize("name", ["BallScrewPlant", "BallScrewController"])
def test_hostile_cases_under_address_and_undefined_behaviour_sanitizers(fmu_dir, tmp_path, name):
    sources = tmp_path / "sources"
    with zipfile.ZipFile(fmu_dir / "native" / f"{name}.fmu") as z:
        for member in z.namelist():
            if member.startswith("sources/"):
                z.extract(member, tmp_path)
    driver = tmp_path / "driver"
    build = subprocess.run(["cc", *WARNINGS, *SANITIZE, f"-I{sources}", "-o", str(driver),
                            *sorted(str(p) for p in sources.glob("*.c")), str(DRIVER), "-lm"],
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stderr
    env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1:detect_stack_use_after_return=1",
           "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
    run = subprocess.run([str(driver)], capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 0 and run.stdout.startswith("done"), (run.returncode, run.stderr[-3000:])
    assert "Sanitizer" not in run.stderr and "runtime error" not in run.stderr, run.stderr[-3000:]


# -- the project's C host (cosim/studies/interop/fmi2_host.c) under the sanitizers ------------------------
HOST_STEP = 1e-3


@pytest.fixture(scope="module")
def sanitized_host():
    """The C host compiled by ``c_host.compiled_host`` (its strict warnings as errors) with the sanitizers."""
    from ballscrew_cosim.cosim.studies.interop.c_host import compiled_host

    with compiled_host(extra=SANITIZE) as exe:
        yield exe


def test_the_c_host_compiles_with_the_native_builds_warnings_as_errors(tmp_path):
    """``c_host.compiled_host`` compiles with the warning flags of the native FMUs' build (the same
    ones: ``cosim`` may not import ``fmu_build``, so the two tuples are held equal here), and a warning
    fails it: the host with one unused variable added is refused with the compiler's message."""
    from ballscrew_cosim.cosim.studies.interop import InteropError, c_host
    from ballscrew_cosim.fmu_build.native_build import CFLAGS

    assert c_host.WARNINGS == tuple(f for f in CFLAGS if f.startswith(("-std=", "-W")))
    assert set(c_host.WARNINGS) <= set(c_host.CFLAGS)
    source = c_host.SOURCE.read_text()
    assert "int main(int argc, char **argv)\n{\n" in source
    warned = tmp_path / "fmi2_host.c"
    warned.write_text(source.replace("int main(int argc, char **argv)\n{\n",
                                     "int main(int argc, char **argv)\n{\n    int unused;\n"))
    with pytest.raises(InteropError, match="unused variable"):
        with c_host.compiled_host(source=warned):
            pass


def _host_cases(native_plant_fmu, work: Path) -> list[tuple[str, list[str], int, str]]:
    """(name, the host's arguments, exit status, a part of its stderr): a run on the native plant and
    hostile arguments and torque files."""
    from fmpy import extract, read_model_description

    md = read_model_description(str(native_plant_fmu))
    vr = {v.name: str(v.valueReference) for v in md.modelVariables}
    plant = extract(str(native_plant_fmu), unzipdir=str(work / "plant"))
    not_an_fmu = work / "not_an_fmu"
    (not_an_fmu / "binaries" / "linux64").mkdir(parents=True)
    libm = next(p for p in (Path("/lib/x86_64-linux-gnu/libm.so.6"), Path("/usr/lib/x86_64-linux-gnu/libm.so.6"))
                if p.exists())
    (not_an_fmu / "binaries" / "linux64" / "BallScrewPlant.so").write_bytes(libm.read_bytes())
    P = PRESETS["dual-mode"]
    torques = [2.0 * P.breakaway_torque * math.sin(2 * math.pi * 2.5 * k * HOST_STEP) for k in range(300)]
    files = {"torque.txt": "".join(f"{u!r}\n" for u in torques), "empty.txt": "", "blank.txt": "\n\n\r\n",
             "malformed.txt": "0.1\n\n0.2\nabc\n", "trailing.txt": "0.1 \n", "nul.txt": "0.1\n0.2\x003\n",
             "nan.txt": "0.1\nnan\n", "huge_number.txt": "0." + "0" * 1_000_000 + "1\n0.25\n",
             "huge_garbage.txt": "1" + "x" * 1_000_000 + "\n"}
    for name, text in files.items():
        (work / name).write_text(text)
    (work / "folder.txt").mkdir()

    def args(torque: str = "torque.txt", fmu: str = plant, model: str = "BallScrewPlant", guid: str = md.guid,
             theta: str = vr["theta"], *more: str) -> list[str]:
        return ["--fmu", fmu, "--model", model, "--guid", guid, "--step", repr(HOST_STEP), "--torque",
                str(work / torque), "--vr-torque", vr["torque"], "--vr-theta", theta, "--vr-x", vr["x"],
                "--vr-sticking", vr["sticking"], "--set", f"{vr['Kr']}={P.Kr!r}", "--set",
                f"{vr['theta0']}={P.theta0!r}", *more]

    return [
        ("the native plant", args(), 0, ""),
        ("an empty torque file", args("empty.txt"), 0, ""),
        ("blank lines only", args("blank.txt"), 0, ""),
        ("a 1 MB line of one number", args("huge_number.txt"), 0, ""),
        ("a 1 MB line of garbage", args("huge_garbage.txt"), 2, "line 1: not a number: 1xxx"),
        ("a missing torque file", args("missing.txt"), 2, "missing.txt: No such file or directory"),
        ("a folder as the torque file", args("folder.txt"), 2, "folder.txt: Is a directory"),
        ("a malformed torque file", args("malformed.txt"), 2, "line 4: not a number: abc"),
        ("a trailing space", args("trailing.txt"), 2, "line 1: not a number: 0.1 "),
        ("a NUL byte", args("nul.txt"), 2, "line 2: a NUL byte"),
        ("a NaN torque", args("nan.txt"), 1, "fmi2DoStep failed at t = 0.001 (status discard)"),
        ("a missing FMU folder", args(fmu=str(work / "none")), 2, "No such file or directory"),
        ("a wrong model identifier", args(model="Nope"), 1, "dlopen"),
        ("a library that is not an FMU", args(fmu=str(not_an_fmu)), 1, "fmi2Instantiate not found"),
        ("a wrong GUID", args(guid="{00000000-0000-0000-0000-000000000000}"), 1, "fmi2Instantiate failed"),
        ("an unknown value reference", args("torque.txt", plant, "BallScrewPlant", md.guid, "4000000"), 1,
         "fmi2GetReal failed at t = 0"),
        ("a value reference out of range", args("torque.txt", plant, "BallScrewPlant", md.guid, "4294967296"), 2,
         "unknown or invalid option --vr-theta 4294967296"),
        ("a refused parameter", args("torque.txt", plant, "BallScrewPlant", md.guid, vr["theta"], "--set",
                                     f"{vr['theta0']}=-1"), 1, "fmi2ExitInitializationMode failed"),
        ("a too long --set", args("torque.txt", plant, "BallScrewPlant", md.guid, vr["theta"], "--set",
                                  "1=" + "9" * 300), 2, "too many or too long --set options"),
        ("65 --set options (2 + 63)", args("torque.txt", plant, "BallScrewPlant", md.guid, vr["theta"],
                                           *["--set", f"{vr['Kr']}=1.0"] * 63), 2,
         "too many or too long --set options"),
        ("a step of 0", [*args()[:6], "--step", "0", *args()[8:]], 2, "--step 0: must be a number > 0"),
        ("an option without its value", [*args(), "--set"], 2, "usage:"),
    ]


def test_the_c_host_under_address_and_undefined_behaviour_sanitizers(sanitized_host, native_plant_fmu, tmp_path):
    """``fmi2_host.c`` built by ``c_host.compiled_host`` (the native build's warnings as errors) with
    ASan, LeakSanitizer and UBSan, in an environment of ``PATH`` alone: on the native plant it prints
    ``model.plant.Plant``'s angles bit for bit; each hostile argument or torque file (missing, a folder,
    malformed, a 1 MB line, a NUL byte, NaN, a library that is not an FMU, a wrong GUID, value references
    unknown or out of range, a refused parameter, too many or too long options) ends with its exit
    status and message; no sanitizer report in any case."""
    from ballscrew_cosim.cosim.studies.interop.c_host import bare_environment

    env = bare_environment(ASAN_OPTIONS="detect_leaks=1:halt_on_error=1:detect_stack_use_after_return=1",
                           UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1")
    outputs = {}
    for name, argv, status, message in _host_cases(native_plant_fmu, tmp_path):
        run = subprocess.run([str(sanitized_host), *argv], capture_output=True, text=True, timeout=120, env=env)
        assert "Sanitizer" not in run.stderr and "runtime error" not in run.stderr, (name, run.stderr[-3000:])
        assert run.returncode == status and message in run.stderr, (name, run.returncode, run.stderr[-2000:])
        outputs[name] = run.stdout.strip().splitlines()
    P = PRESETS["dual-mode"]
    plant, state, expected = Plant(P), PlantState(), [0.0]
    for k in range(300):
        state = plant.advance(state, 2.0 * P.breakaway_torque * math.sin(2 * math.pi * 2.5 * k * HOST_STEP), HOST_STEP)
        expected.append(state.theta)
    assert [float(line.split(",")[1]) for line in outputs["the native plant"][1:]] == expected
    assert len(outputs["an empty torque file"]) == len(outputs["blank lines only"]) == 2  # the header, t = 0
    assert len(outputs["a 1 MB line of one number"]) == 4  # two steps: the line is one value
