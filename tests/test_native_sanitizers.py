"""Memory safety of the native FMUs (issue 20 item 5): each FMU's shipped sources, compiled together
with a hostile host (``tests/native_hostile_driver.c``) under AddressSanitizer (with LeakSanitizer) and
UndefinedBehaviorSanitizer, with warnings as errors, run every hostile parameter, input, call and state
case of the Python matrices, and 20,000 random states with a correct checksum: no report, exit 0.

A C driver rather than the FMU in this Python process: ASan in a Python host needs libasan preloaded.
"""
from __future__ import annotations

import os
import subprocess
import zipfile
from pathlib import Path

import pytest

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
