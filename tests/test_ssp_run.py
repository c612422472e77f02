"""The SSP runner (``cosim.fmi.ssp_reader``): our archive read into the arguments of ``simulate_system`` (the
start values of each parameter set, the connections, the default experiment), the runs of both
parameter sets against the master's closed loop, bit for bit, and hostile archives refused in one line
with nothing left in the temporary folder."""
from __future__ import annotations

import gc
import zipfile
from pathlib import Path

import pytest

from ballscrew_cosim.cosim.fmi import fmu as fmu_module
from ballscrew_cosim.cosim.fmi.errors import FmuError
from ballscrew_cosim.cosim.fmi.simulate import simulate_system
from ballscrew_cosim.cosim.fmi.ssp_reader import read_ssp
from ballscrew_cosim.cosim.loop.scenario import Scenario, closed_loop
from ballscrew_cosim.model.system import COMPONENTS, CONNECTIONS, RECORD, LoopSetup

SSD = "SystemStructure.ssd"
PLANT_SSV = "resources/parameters/dual-mode/plant.ssv"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"


@pytest.fixture(scope="module")
def ssp(fmu_dir):
    return fmu_dir / "BallScrewSystem.ssp"  # written by the session's build (fmu_build.build.build_all)


@pytest.fixture
def tmpdir_empty(child_env, monkeypatch):
    """The temporary folder of the test (fresh and empty): what the reader leaves there is seen."""
    folder = Path(child_env["TMPDIR"])
    monkeypatch.setattr("tempfile.tempdir", str(folder))
    return folder


def _variant(ssp: Path, dest: Path, edits: dict | None = None, extra: dict[str, bytes] | None = None) -> Path:
    """A copy of ``ssp`` with entries edited (name -> (old, new) bytes replaced once) and ``extra`` added."""
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename in (edits or {}):
                old, new = edits[info.filename]
                assert old in data, (info.filename, old)
                data = data.replace(old, new, 1)
            zout.writestr(info, data)
        for name, data in (extra or {}).items():
            zout.writestr(zipfile.ZipInfo(name), data)
    return dest


# -- the reader -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("parameter_set, preset", [(None, "dual-mode"), ("dual-mode", "dual-mode"),
                                                   ("table1", "table1")])
def test_reads_components_connections_experiment_and_the_preset(ssp, tmpdir_empty, parameter_set, preset):
    with read_ssp(ssp, parameter_set) as system:
        expected = LoopSetup(preset=preset).start_values()
        assert system.start_values == expected
        assert {k: type(v) for k, v in system.start_values.items()} == {k: type(v) for k, v in expected.items()}
        assert system.connections == list(CONNECTIONS)
        assert (system.start_time, system.stop_time) == (0.0, 4.0)
        assert system.parameter_sets == ("dual-mode", "table1") and system.parameter_set == parameter_set
        assert tuple(system.fmus) == COMPONENTS and all(p.is_file() for p in system.fmus.values())
        assert [p.parent for p in system.fmus.values()] == [system.folder] * 2
        assert system.folder.parent == tmpdir_empty and system.folder.name.startswith("bscosim_ssp_")
        args = system.arguments(step=1e-4, start_time=None)
        assert args == {"fmus": system.fmus, "connections": system.connections, "start_values": expected,
                        "start_time": 0.0, "stop_time": 4.0, "step": 1e-4}
    assert list(tmpdir_empty.iterdir()) == []


def test_unknown_parameter_set_lists_the_names_available(ssp, tmpdir_empty):
    with pytest.raises(ValueError) as info:
        read_ssp(ssp, "table2")
    assert str(info.value) == f"{ssp}: parameter set 'table2' is unknown (available: dual-mode, table1)"
    assert list(tmpdir_empty.iterdir()) == []


def test_extraction_removed_at_close_and_at_garbage_collection(ssp, tmpdir_empty):
    system = read_ssp(ssp)
    system.close()
    system.close()  # once: later calls do nothing
    assert list(tmpdir_empty.iterdir()) == []
    system = read_ssp(ssp)
    assert len(list(tmpdir_empty.iterdir())) == 1
    del system
    gc.collect()
    assert list(tmpdir_empty.iterdir()) == []


INLINE = (b'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
          b'<ssv:ParameterSet xmlns:ssv="' + SSV_NS.encode() + b'" version="1.0" name="inline"><ssv:Parameters>'
          b'<ssv:Parameter name="plant.J"><ssv:Real value="0.0005" unit="kg.m2"/></ssv:Parameter>'
          b'<ssv:Parameter name="plant.no_such_variable"><ssv:Integer value="1"/></ssv:Parameter>'
          b'<ssv:Parameter name="unbound"><ssv:Integer value="1"/></ssv:Parameter>'
          b'</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')


def test_system_level_inline_binding_takes_precedence_and_replaces_the_component_set(ssp, tmp_path, tmpdir_empty):
    """SSP 1.0: a system's bindings override its components' (names ``element.variable``); names that
    match no variable are ignored. Chosen by name, the set replaces the default values of ``plant``."""
    edited = _variant(ssp, tmp_path / "inline.ssp", {SSD: (b"<ssd:Elements>", INLINE + b"<ssd:Elements>")})
    default = LoopSetup(preset="dual-mode").start_values()
    with read_ssp(edited) as system:
        assert system.start_values == {**default, "plant.J": 0.0005}
        assert system.parameter_sets == ("dual-mode", "inline", "table1")
    with read_ssp(edited, "inline") as system:
        assert system.start_values == {**{k: v for k, v in default.items() if not k.startswith("plant.")},
                                       "plant.J": 0.0005}
    assert list(tmpdir_empty.iterdir()) == []


# -- the runs -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("parameter_set, preset", [(None, "dual-mode"), ("table1", "table1")])
def test_run_equals_the_master_run_of_the_preset_bit_for_bit(ssp, plant_file, controller_file, tmpdir_empty,
                                                              parameter_set, preset):
    stop = 1.0  # 10,000 steps (the SSP's default experiment, 0 to 4 s, is read in the test above)
    master = closed_loop(Scenario(preset=preset, stop_time=stop), plant_file, controller_file).run(stop)
    assert master.completed, master.error
    with read_ssp(ssp, parameter_set) as system:
        data = simulate_system(**system.arguments(step=1e-4, stop_time=stop, record=RECORD))
    assert data.dtype.names == ("time", *RECORD) and len(data) == len(master.data) == 10_001
    for name in data.dtype.names:
        assert data[name].tobytes() == master.data[name].astype(data[name].dtype).tobytes(), name
    assert list(tmpdir_empty.iterdir()) == []


# -- hostile archives -----------------------------------------------------------------------------------
_PLANT = b'source="resources/BallScrewPlant.fmu"'
_CONNECTION = b'endElement="plant" endConnector="torque"/>'
_SSV = (b'<?xml version="1.0"?>%b<ssv:ParameterSet xmlns:ssv="' + SSV_NS.encode() + b'" version="1.0" name="dual-mode">'
        b'<ssv:Parameters><ssv:Parameter name="J"><ssv:Real value="0.00025"/></ssv:Parameter></ssv:Parameters>'
        b'</ssv:ParameterSet>')  # a valid SSV after the XML declaration and what is put in for %b
HOSTILE = {
    "zip slip": ({}, {"../outside.txt": b"x"}, "the entry '../outside.txt' points outside the archive"),
    "absolute entry": ({}, {"/tmp/abs.txt": b"x"}, "the entry '/tmp/abs.txt' points outside the archive"),
    "component outside resources": ({SSD: (_PLANT, b'source="table1.ssd"')}, {},
                                    "SystemStructure.ssd: Component 'plant': source 'table1.ssd' is not in the "
                                    "archive's resources/ folder"),
    "binding outside resources": ({SSD: (PLANT_SSV.encode(), b"plant.ssv")}, {"plant.ssv": _SSV % b""},
                                  "source 'plant.ssv' is not in the archive's resources/ folder"),
    "missing binding source": ({SSD: (PLANT_SSV.encode(), b"resources/../../x.ssv")}, {},
                               "ParameterBinding source 'resources/../../x.ssv' is not in the archive"),
    "missing component source": ({SSD: (_PLANT, b'source="resources/Other.fmu"')}, {},
                                 "Component source 'resources/Other.fmu' is not in the archive"),
    "nested system": ({SSD: (b"<ssd:Elements>", b'<ssd:Elements><ssd:System name="sub"/>')}, {},
                      "SystemStructure.ssd: System 'sub': nested systems and signal dictionary references are "
                      "not supported"),
    "system connectors": ({SSD: (b"<ssd:Elements>", b'<ssd:Connectors><ssd:Connector name="c" kind="input"/>'
                                                    b'</ssd:Connectors><ssd:Elements>')}, {},
                          "system 'BallScrewSystem': system-level connectors are not supported"),
    "signal dictionary": ({SSD: (b"</ssd:Connections>", b'</ssd:Connections><ssd:SignalDictionaries>'
                                 b'<ssd:SignalDictionary name="d" source="resources/d.ssb"/>'
                                 b'</ssd:SignalDictionaries>')},
                          {}, "signal dictionaries are not supported"),
    "unit conversion on a connection": ({SSD: (_CONNECTION, b'endElement="plant" endConnector="torque">'
                                               b'<ssc:LinearTransformation factor="2"/></ssd:Connection>')}, {},
                                        "connection controller.torque -> plant.torque: LinearTransformation (a unit "
                                        "or value conversion) is not supported"),
    "unknown connector": ({SSD: (_CONNECTION, b'endElement="plant" endConnector="nosuch"/>')}, {},
                          "connection controller.torque -> plant.nosuch: plant.nosuch is not a connector"),
    "connector not of the FMU's type": ({SSD: (b'<ssd:Connector name="torque" kind="input">\n            '
                                               b'<ssc:Real unit="N.m"/>',
                                               b'<ssd:Connector name="torque" kind="input"><ssc:Integer/>')}, {},
                                        "connector plant.torque: declared Integer, the FMU's variable is Real"),
    "connector in another unit": ({SSD: (b'<ssc:Real unit="N.m"/>', b'<ssc:Real unit="rad"/>')}, {},
                                  "connector plant.torque: unit 'rad', the FMU's variable is in 'N.m' (unit "
                                  "conversions are not supported)"),
    "model exchange": ({SSD: (b'implementation="CoSimulation"', b'implementation="ModelExchange"')}, {},
                       "implementation 'ModelExchange' is not supported"),
    "parameter mapping": ({SSD: (b'source="' + PLANT_SSV.encode() + b'"/>', b'source="' + PLANT_SSV.encode()
                                 + b'"><ssd:ParameterMapping source="resources/m.ssm"/></ssd:ParameterBinding>')},
                          {}, "Component 'plant': parameter mappings are not supported"),
    "value not of its type": ({PLANT_SSV: (b'value="0.00025"', b'value="abc"')}, {},
                              f"{PLANT_SSV}: attribute value='abc': value doesn't match any pattern"),
    "value of another type": ({PLANT_SSV: (b'<ssv:Real value="0.00025" unit="kg.m2"/>', b'<ssv:Integer value="1"/>')},
                              {}, "SystemStructure.ssd: parameter set 'dual-mode': plant.J: the value '1' is "
                                  "Integer, the variable is Real"),
    "value in another unit": ({PLANT_SSV: (b'value="0.00025" unit="kg.m2"', b'value="0.25" unit="g.m2"')}, {},
                              "plant.J: unit 'g.m2', the FMU's variable is in 'kg.m2' (unit conversions are not "
                              "supported)"),
    "entity expansion": ({PLANT_SSV: (b'<ssv:ParameterSet', b'<!DOCTYPE x [<!ENTITY a "aaaaaaaa">]><ssv:ParameterSet')},
                         {}, f"{PLANT_SSV}: cannot be read as XML (Entities are forbidden"),
    # a binding source is validated as an SSV whatever its extension (fmpy's read_ssv reads any source with
    # lxml's defaults: entities expanded, a billion laughs and a non-XML source were tracebacks)
    "binding source of another extension with an entity": (
        {SSD: (PLANT_SSV.encode(), b"resources/p.xml")},
        {"resources/p.xml": _SSV % b'<!DOCTYPE l [<!ENTITY x "0.00025">]>'},
        "resources/p.xml: cannot be read as XML (Entities are forbidden"),
    "binding source not XML": ({SSD: (PLANT_SSV.encode(), b"resources/p.txt")}, {"resources/p.txt": b"junk <<<"},
                               "resources/p.txt: cannot be read as XML (invalid XML syntax"),
    "binding source an FMU": ({SSD: (PLANT_SSV.encode(), b"resources/BallScrewPlant.fmu")}, {},
                              "resources/BallScrewPlant.fmu: cannot be read as XML (invalid XML syntax"),
    "binding source XML but not an SSV": ({SSD: (PLANT_SSV.encode(), b"resources/p.xml")}, {"resources/p.xml": b"<a/>"},
                                          "resources/p.xml: 'a' is not an element of the schema"),
    "binding source an SSD": ({SSD: (PLANT_SSV.encode(), b"table1.ssd")}, {},
                              "table1.ssd: '{http://ssp-standard.org/SSP1/SystemStructureDescription}SystemStructure"
                              "Description' is not an element of the schema"),
    # issue 12, hostile finding 11: named by the archive entry, not by the temporary copy /tmp/bscosim_ssp_.../0_x.fmu
    "component not a zip": ({SSD: (_PLANT, b'source="resources/x.fmu"')}, {"resources/x.fmu": b"not a zip"},
                            "component 'plant' (resources/x.fmu): not a valid FMU (File is not a zip file)"),
    "component name with a dot": ({SSD: (b'<ssd:Component name="plant"', b'<ssd:Component name="pl.ant"')}, {},
                                  "SystemStructure.ssd: Component 'pl.ant': a component name may not hold '.'"),
}


@pytest.mark.parametrize("case", list(HOSTILE))
def test_hostile_archive_refused_in_one_line(ssp, tmp_path, tmpdir_empty, case):
    edits, extra, message = HOSTILE[case]
    bad = _variant(ssp, tmp_path / "bad.ssp", edits, extra)
    with pytest.raises(FmuError) as info:
        read_ssp(bad)
    assert str(info.value).startswith(f"{bad}: ") and message in str(info.value) and "\n" not in str(info.value), \
        str(info.value)
    assert list(tmpdir_empty.iterdir()) == []


def test_ssv_text_that_looks_like_a_path_is_not_opened(ssp, tmp_path, tmpdir_empty):
    """An SSV entry whose text is a path: xmlschema took a text that does not look like XML for a path
    and validated the file outside the archive (a valid SSV here), then fmpy's lxml failed on the entry
    itself with a traceback. It is refused as the entry that is not XML."""
    with zipfile.ZipFile(ssp) as z:
        text = z.read(PLANT_SSV)
    outside = tmp_path / "outside.ssv"
    outside.write_bytes(text)
    bad = _variant(ssp, tmp_path / "bad.ssp", {PLANT_SSV: (text, str(outside).encode())})
    with pytest.raises(FmuError) as info:
        read_ssp(bad)
    assert str(info.value).startswith(f"{bad}: not valid SSP 1.0: {PLANT_SSV}: cannot be read as XML (invalid XML "
                                      "syntax"), str(info.value)
    assert list(tmpdir_empty.iterdir()) == []


@pytest.mark.parametrize("limit, message", [("MAX_ENTRIES", "the archive has 8 entries (must be at most 7)"),
                                            ("MAX_UNCOMPRESSED", "the archive unpacks to")])
def test_archive_beyond_the_fmu_limits_refused(ssp, tmpdir_empty, monkeypatch, limit, message):
    monkeypatch.setattr(fmu_module, limit, 7)
    with pytest.raises(FmuError) as info:
        read_ssp(ssp)
    assert str(info.value).startswith(f"{ssp}: {message}"), str(info.value)
    assert list(tmpdir_empty.iterdir()) == []


def test_not_an_archive_and_no_file(tmp_path, tmpdir_empty):
    bad = tmp_path / "bad.ssp"
    bad.write_text("not a zip")
    with pytest.raises(FmuError, match=r"bad.ssp: not a valid SSP \(File is not a zip file\)$"):
        read_ssp(bad)
    with pytest.raises(FmuError, match="does not exist"):
        read_ssp(tmp_path / "none.ssp")
    assert list(tmpdir_empty.iterdir()) == []
