"""Hostile input, third round (issue 21 items 3, 4, 12, 13): SSP documents built to be slow or deep, and
the messages of refusals.

Each command line runs in a child process under an address-space limit and a timeout
(:func:`tests.cli_batch.cli_batch`) and must end with exit 2 and one line (``ballscrew: error: ...``),
nothing written, nothing left in the temporary folder.

* Item 3: xmlschema's time is quadratic in the errors of one element: a component with 20,000
  unknown attributes (a 244 KB SSD) took over 20 s, 100,000 over 40 s, 20,000 bad SSV attributes
  over 40 s. The attributes per element are now bounded before validation
  (:data:`.ssp_schema.MAX_ATTRIBUTES`): the three together must be refused within
  :data:`SCHEMA_SECONDS` (measured 3 s for the batch, the child's start included, 10 s on a loaded machine).
* Item 4: an SSD or SSV nested 256 to 999 deep passed the schema check and was then lxml's
  ``XMLSyntaxError: Excessive depth`` traceback; the nesting is bounded first
  (:data:`.ssp_schema.MAX_DEPTH`).
* Item 12: a wrong-GUID FMU inside an SSP was named by its temporary copy; a 60 KB ``--set`` string
  was echoed whole; ``--error-scale`` on a parameter was accepted; ``ballscrew simulate DIR`` said
  "does not exist" for a folder.
* Item 13: ``--plot`` of values near 1e308 was a matplotlib traceback (``arange: cannot compute
  length``); an FMU's long logged message is cut in a refusal.
"""
from __future__ import annotations

import re
import time
import zipfile
from pathlib import Path

import pytest

from ballscrew_cosim.cosim.files.values import SHOWN, shown
from ballscrew_cosim.cosim.fmi.fmu import MAX_MESSAGE, FmuFile, LogRecord
from ballscrew_cosim.cosim.fmi.ssp_schema import MAX_ATTRIBUTES, MAX_DEPTH, validate_ssp
from tests.cli_batch import cli_batch

SCHEMA_SECONDS = 60.0  # [s] for the batch of item 3 (measured 3 s idle, 10 s on a loaded machine; unbounded over 100 s)
SSD = "SystemStructure.ssd"
PLANT_SSV = "resources/parameters/dual-mode/plant.ssv"
_SSD_ONE = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0"
  name="S"><ssd:System name="S"><ssd:Elements>
  <ssd:Component name="ft" type="application/x-fmu-sharedlibrary" source="resources/ft.fmu"/>
</ssd:Elements></ssd:System></ssd:SystemStructureDescription>
"""


@pytest.fixture(scope="module")
def ssp(fmu_dir) -> Path:
    return fmu_dir / "BallScrewSystem.ssp"


def _variant(src: Path, dest: Path, name: str, old: bytes, new: bytes) -> Path:
    """A copy of the archive ``src`` with ``old`` replaced once by ``new`` in its entry ``name``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == name:
                assert old in data, (name, old)
                data = data.replace(old, new, 1)
            zout.writestr(info, data)
    return dest


def _attributes(n: int) -> bytes:
    return b"".join(b' a%d="x"' % i for i in range(n))


def _nested(n: int, annotations: bytes) -> bytes:
    """An annotation holding elements nested ``n`` deep (the schemas allow any content there)."""
    return (annotations + b'<ssc:Annotation type="x">' + b"<x>" * n + b"</x>" * n + b"</ssc:Annotation>"
            + annotations.replace(b"<", b"</", 1))


def _assert_refused(results, cases: dict, out: Path, child_env) -> None:
    for (case, message), (code, stderr, same_cwd) in zip(cases.items(), results, strict=True):
        assert code == 2 and re.fullmatch(rf"ballscrew: error: {message}\n", stderr), (case, code, stderr[:500])
        assert same_cwd and not out.exists(), case
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


def test_many_attributes_are_refused_fast(ssp, tmp_path, child_env):
    component = b'<ssd:Component name="plant"'
    parameter = b'<ssv:Parameter name="J"'
    cases = {
        _variant(ssp, tmp_path / "a20k.ssp", SSD, component, component + _attributes(20_000)):
            rf"{SSD}: element 'Component' at line 5 has 20005 attributes \(must be at most {MAX_ATTRIBUTES}\)",
        _variant(ssp, tmp_path / "a100k.ssp", SSD, component, component + _attributes(100_000)):
            rf"{SSD}: element 'Component' at line 5 has 100005 attributes \(must be at most {MAX_ATTRIBUTES}\)",
        _variant(ssp, tmp_path / "ssv20k.ssp", PLANT_SSV, parameter, parameter + _attributes(20_000)):
            rf"{PLANT_SSV}: element 'Parameter' at line 4 has 20001 attributes \(must be at most {MAX_ATTRIBUTES}\)",
    }
    out = tmp_path / "out.csv"
    start = time.monotonic()
    results = cli_batch([["simulate", str(path), "--out", str(out)] for path in cases], child_env)
    seconds = time.monotonic() - start
    messages = {path.name: rf"{re.escape(str(path))}: not valid SSP 1.0: {m}" for path, m in cases.items()}
    _assert_refused(results, messages, out, child_env)
    assert seconds < SCHEMA_SECONDS, seconds


def test_deep_nesting_is_refused_in_one_line(ssp, tmp_path, child_env):
    ssd_end, ssv_end = b"</ssd:System>", b"</ssv:ParameterSet>"
    cases = {}
    for depth in (MAX_DEPTH, 256, 300, 999):  # the annotation adds 3 levels to the System's 2
        path = _variant(ssp, tmp_path / f"ssd{depth}.ssp", SSD, ssd_end,
                        _nested(depth, b"<ssd:Annotations>") + ssd_end)
        cases[path] = (rf"{SSD}: elements nested {MAX_DEPTH + 1} levels deep at line \d+ \(must be at most "
                       rf"{MAX_DEPTH}\)" if depth == MAX_DEPTH else
                       rf"{SSD}: elements nested (\d+|256 or more) levels deep at line \d+ \(must be at most "
                       rf"{MAX_DEPTH}\)")
    for depth in (300, 999):
        path = _variant(ssp, tmp_path / f"ssv{depth}.ssp", PLANT_SSV, ssv_end,
                        _nested(depth, b"<ssv:Annotations>") + ssv_end)
        cases[path] = rf"{PLANT_SSV}: elements nested (\d+|256 or more) levels deep at line \d+ \(must be at most " \
                      rf"{MAX_DEPTH}\)"
    out = tmp_path / "out.csv"
    results = cli_batch([["simulate", str(path), "--out", str(out)] for path in cases], child_env)
    messages = {path.name: rf"{re.escape(str(path))}: not valid SSP 1.0: {m}" for path, m in cases.items()}
    _assert_refused(results, messages, out, child_env)


def test_nesting_within_the_limit_is_valid(ssp, tmp_path):
    """An annotation nesting the document to exactly :data:`MAX_DEPTH` levels passes the check."""
    path = _variant(ssp, tmp_path / "ok.ssp", SSD, b"</ssd:System>",
                    _nested(MAX_DEPTH - 5, b"<ssd:Annotations>") + b"</ssd:System>")
    assert validate_ssp(path) == []


def _wrong_guid_ssp(gain: Path, tmp_path: Path) -> Path:
    """An SSP of one component ``ft``: the Gain FMU whose modelDescription GUID differs from its binary's."""
    with zipfile.ZipFile(gain) as z:
        entries = {info.filename: z.read(info) for info in z.infolist()}
    entries["modelDescription.xml"] = entries["modelDescription.xml"].replace(b"{423e94e1", b"{00000000")
    fmu = tmp_path / "ft.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    path = tmp_path / "guid.ssp"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr(SSD, _SSD_ONE)
        z.write(fmu, "resources/ft.fmu")
    return path


def test_messages(conformance_fmus, tmp_path, child_env):
    out = tmp_path / "out.csv"
    guid = _wrong_guid_ssp(conformance_fmus["Gain"], tmp_path)
    long = "x" * 60_000
    folder = tmp_path / "a_folder"
    folder.mkdir()
    integrator, types = conformance_fmus["Integrator"], conformance_fmus["Types"]
    cases = {
        "wrong GUID in an SSP": (
            [str(guid)],
            rf"{re.escape(str(guid))}: resources/ft\.fmu: instance 'ft': fmi2Instantiate failed \(returned NULL\): "
            r"fmi2Instantiate: the GUID differs from the modelDescription's \{423e94e1-6f72-50b5-a1ed-0eba12b06e89\}"),
        "a 60 KB string": (
            ["--fmu", f"t={types}", "--set", f"t.p_string={long}"],
            rf"t: setting p_string = '{'x' * SHOWN}'\.\.\. \(60000 characters\) failed at t = 0 s \(status error\); "
            r"log: fmi2SetString: a string of 60000 bytes for p_string \(at most 63\)"),
        "--error-scale on a parameter": (
            ["--fmu", f"i={integrator}", "--tolerance", "1e-3", "--error-scale", "i.x0=1", "--record", "i.x0"],
            r"error scale i\.x0: the variable is a parameter, not an output \(only outputs are error-scaled\)"),
        "a folder as the system": (
            [str(folder)], rf"SSP file '{re.escape(str(folder))}' is a folder, not an SSP file \(a zip archive\)"),
    }
    results = cli_batch([["simulate", *argv, "--out", str(out)] for argv, _ in cases.values()], child_env)
    _assert_refused(results, {case: message for case, (_, message) in cases.items()}, out, child_env)


def test_plot_of_values_near_the_largest_double(conformance_fmus, tmp_path, child_env):
    """Outputs of 1.7e308 (constant) and from 1.79e308 to -2.1e307 (a ramp), on a time axis to
    1.7e308 s: each axis is drawn in units of 1e308 (the PNG is written, exit 0)."""
    gain, integrator = conformance_fmus["Gain"], conformance_fmus["Integrator"]
    out, plot, far = tmp_path / "out.csv", tmp_path / "plot.png", tmp_path / "far.png"
    values = ["--set", "i.x0=1.79e308", "--set", "i.u=-1e308"]
    results = cli_batch([
        ["simulate", "--fmu", f"g={gain}", "--fmu", f"i={integrator}", "--set", "g.b=1.7e308", *values,
         "--out", str(out), "--plot", str(plot)],
        ["simulate", "--fmu", f"i={integrator}", *values, "--stop-time", "1.7e308", "--step", "1e307",
         "--out", str(out), "--plot", str(far)]], child_env)
    for code, stderr, _ in results:
        assert code == 0, stderr
    assert plot.read_bytes()[:8] == far.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert list(Path(child_env["TMPDIR"]).iterdir()) == []


def test_long_values_and_log_messages_are_cut(conformance_fmus):
    assert shown("y" * (SHOWN + 1)) == repr("y" * SHOWN) + f"... ({SHOWN + 1} characters)"
    assert shown("y" * SHOWN) == repr("y" * SHOWN) and shown(1.5) == "1.5"
    assert shown(list(range(100))) == repr(list(range(100)))[:SHOWN] + f"... ({len(repr(list(range(100))))} characters)"
    with FmuFile(conformance_fmus["Gain"]) as fmu:
        instance = fmu.instantiate("g")
        try:
            instance.log.append(LogRecord("g", "error", "", "value " + "z" * 60_000))
            message = instance.last_message()
            assert len(message) == MAX_MESSAGE and message == ("value " + "z" * 60_000)[:MAX_MESSAGE - 3] + "..."
        finally:
            instance.free()
