"""Hostile input to ``ballscrew simulate`` (hostile tester H's findings on issue 12, items 1, 5 and 6):
crafted FMUs (no binary for this platform, a binary that does not load, fmi2Instantiate returning NULL,
20,001 outputs), a folder given as an FMU, and an input CSV whose header has a million columns. Each is
refused with one line naming the value and the limit (exit 2, no traceback, nothing written, the
working folder unchanged, nothing left in the temporary folder).

The cases ran out of memory or changed the process's working folder before their fix, so they run in a
child process under an address-space limit (:data:`MEMORY_LIMIT`, the limit the memory check itself
must take into account) and a timeout. The crafted files are rewritten from the session's conformance
FMUs (``tests/conformance``) into the test's folder.
"""
from __future__ import annotations

import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

from tests.cli_batch import MEMORY_LIMIT, cli_batch


def _rewrite(src: Path, dest: Path, model_description=None, drop=(), add=None) -> Path:
    """``src`` rewritten to ``dest``: its modelDescription passed through ``model_description`` (text ->
    text), the entries starting with one of ``drop`` left out, ``add`` (name -> bytes) added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename.startswith(tuple(drop)):
                continue
            data = zin.read(info)
            if info.filename == "modelDescription.xml" and model_description is not None:
                data = model_description(data.decode()).encode()
            zout.writestr(info, data)
        for name, data in (add or {}).items():
            zout.writestr(name, data)
    return dest


def _many_outputs(md: str, n: int = 20_000) -> str:
    """Gain with ``n`` more Real outputs (aliases of ``y``), each listed in ModelStructure/Outputs."""
    extra = "".join(f'<ScalarVariable name="o{i}" valueReference="3" causality="output" variability="continuous">'
                    f'<Real/></ScalarVariable>' for i in range(n))
    md = md.replace("</ModelVariables>", extra + "</ModelVariables>")
    return md.replace("</Outputs>", "".join(f'<Unknown index="{5 + i}" dependencies="3"/>' for i in range(n))
                      + "</Outputs>")


def test_hostile_simulate_refused_in_one_line(conformance_fmus, child_env, tmp_path):
    gain, types = conformance_fmus["Gain"], conformance_fmus["Types"]
    with zipfile.ZipFile(gain) as z:
        binary = next(n for n in z.namelist() if n.startswith("binaries/linux64/"))
    wide = tmp_path / "million_columns.csv"  # 11.9 MB: took 5.8 GB in Arrow before it was refused
    wide.write_text("time," + ",".join(f"t.c{i}" for i in range(1_000_000)) + "\n" + "0," * 1_000_000 + "0\n")
    out = tmp_path / "out.csv"
    cases = {  # command line -> the refusal (a regular expression of the line after "ballscrew: error: ")
        "no binary": ([f"--fmu=a={_rewrite(gain, tmp_path / 'nobin.fmu', drop=['binaries/'])}"],
                      r".*nobin\.fmu: instance 'a': cannot load the FMU's binary \(Cannot find shared library "
                      rf"{re.escape(binary)}\.\)"),
        "binary that does not load": (
            [f"--fmu=a={_rewrite(gain, tmp_path / 'badbin.fmu', drop=['binaries/'], add={binary: b'not an ELF'})}"],
            rf".*badbin\.fmu: instance 'a': cannot load the FMU's binary \(Failed to load shared library "
            rf"{re.escape(binary)}\. {re.escape(binary)}: .*\)"),
        "fmi2Instantiate returns NULL": (
            [f"--fmu=a={_rewrite(gain, tmp_path / 'guid.fmu', lambda md: md.replace('{423e94e1', '{00000000'))}"],
            r".*guid\.fmu: instance 'a': fmi2Instantiate failed \(returned NULL\): fmi2Instantiate: the GUID differs "
            r"from the modelDescription's \{423e94e1-6f72-50b5-a1ed-0eba12b06e89\}"),
        "a folder": ([f"--fmu=a={tmp_path}"], rf"FMU file '{re.escape(str(tmp_path))}' is a folder, not an FMU file "
                                              r"\(a zip archive\)"),
        "20001 outputs under the address-space limit": (
            [f"--fmu=a={_rewrite(gain, tmp_path / 'many.fmu', _many_outputs)}", "--stop-time", "2", "--step", "1e-4"],
            r"--stop-time: stop time 2 s with step 0\.0001 s: 20001 recorded rows need [0-9.]+ GB of memory, more "
            r"than the limit "
            r"of [0-9.]+ GB \(50 % of the available memory\).*"),
        "a million input columns": ([f"--fmu=t={types}", "--input", str(wide)],
                                    rf"--input: input table '{re.escape(str(wide))}': the header has 1000001 "
                                    r"columns, more "
                                    r"than the limit of \d+"),
    }
    results = cli_batch([["simulate", *argv, "--out", str(out)] for argv, _ in cases.values()], child_env)
    for (case, (_, message)), (code, stderr, same_cwd) in zip(cases.items(), results, strict=True):
        assert code == 2 and re.fullmatch(rf"ballscrew: error: {message}\n", stderr), (case, code, stderr)
        assert same_cwd, f"{case}: the working folder changed"
        assert not out.exists(), case
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


def test_available_memory_counts_the_address_space_limit(child_env):
    """Under an address-space limit below the machine's memory, the memory counted is at most what the
    limit leaves above the process's address space (it was MemAvailable alone, 24 GB under 4 GiB)."""
    script = textwrap.dedent(f"""
        import resource
        from ballscrew_cosim.cosim.fmi.memory import available_memory
        resource.setrlimit(resource.RLIMIT_AS, ({MEMORY_LIMIT}, {MEMORY_LIMIT}))
        with open("/proc/self/status") as f:  # before: the address space only grows
            used = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmSize:"))
        room = {MEMORY_LIMIT} - used
        print(available_memory(), room)
    """)
    child = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, env=child_env)
    available, room = map(int, child.stdout.split())
    assert 0 < available <= room < MEMORY_LIMIT, (available, room)
    assert available > room - 2**20  # VmSize read just before it: within 1 MiB
