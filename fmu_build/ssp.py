"""Write ``BallScrewSystem.ssp``: the closed loop as an SSP 1.0 archive (System Structure and Parameterization).

Contents of the archive::

    SystemStructure.ssd                      the system with the default preset (dual-mode) bound
    table1.ssd                               the same system with the table1 preset bound (a variant)
    resources/BallScrewPlant.fmu             component "plant"
    resources/BallScrewController.fmu        component "controller"
    resources/parameters/<preset>/plant.ssv       one ParameterSet (SSV) per preset and component:
    resources/parameters/<preset>/controller.ssv  exactly ``LoopSetup(preset=...).start_values()``

The system (components, connections, start values) is the system description ``model/system.py``: it
connects ``controller.torque -> plant.torque`` and ``plant.theta -> controller.theta``; every input and
output of both FMUs is a connector, with its type and unit (the units and their base-unit exponents are
taken from the FMUs' ``UnitDefinitions``).
``DefaultExperiment`` is ``startTime = 0``, ``stopTime = 4``, with an OSP annotation giving libcosim the
communication step 1e-4 s (libcosim reads ``osp:FixedStepAlgorithm baseStepSize``; other tools ignore it).

Why one SSD per preset and not two ``ParameterBinding`` elements in one SSD: SSP 1.0 applies *all* the
bindings of an element, later ones overriding earlier ones (``TParameterBindings`` in
SystemStructureDescription.xsd), so two bindings would not be alternatives but one merged set. An SSP
archive may instead hold several SSD files, ``SystemStructure.ssd`` being the default variant. Each SSD
binds, per component, the SSV of its preset (component-level bindings with the FMU's variable names:
that is what libcosim's SSP loader applies; it ignores system-level bindings).

The archive is validated against the SSP 1.0 schemas by ``cosim.ssp_schema.validate_ssp`` (the engine
owns the schemas: its SSP runner validates what it reads, and the engine does not import the build);
``ballscrew ssp`` builds and validates.
"""
from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.dom import minidom

from ..model import checks
from ..model.system import COMPONENTS as INSTANCES
from ..model.system import CONNECTIONS, MODEL_NAMES, SSP_NAME, LoopSetup
from .slaves.model_description import attribute, child
from .staging import publish, staged

SYSTEM_NAME = "BallScrewSystem"
DEFAULT_PRESET = "dual-mode"
START_TIME, STOP_TIME, STEP = 0.0, 4.0, 1e-4
#: The system's components (instance name, model name of its FMU), in the description's order.
COMPONENTS = tuple((name, MODEL_NAMES[name]) for name in INSTANCES)

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
_BASE_UNIT_ATTRIBUTES = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


@dataclass(frozen=True)
class FmuVariable:
    name: str
    type: str  # Real, Integer, Boolean, String
    causality: str
    unit: str | None


@dataclass(frozen=True)
class FmuInterface:
    """What the SSD needs of an FMU, read from its modelDescription.xml."""

    model_name: str
    guid: str
    variables: dict[str, FmuVariable]
    units: dict[str, dict[str, str]]  # unit name: BaseUnit attributes


def read_interface(fmu: Path) -> FmuInterface:
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    units = {}
    for unit in root.findall("UnitDefinitions/Unit"):
        base = unit.find("BaseUnit")
        units[attribute(unit, "name")] = dict(base.attrib) if base is not None else {}
    variables = {}
    for sv in child(root, "ModelVariables"):
        typed = sv[0]
        name = attribute(sv, "name")
        variables[name] = FmuVariable(name, typed.tag, sv.get("causality", "local"), typed.get("unit"))
    return FmuInterface(attribute(root, "modelName"), attribute(root, "guid"), variables, units)


def preset_parameters(preset: str) -> dict[str, dict[str, float | int | bool]]:
    """``LoopSetup(preset=preset).start_values()`` (the default loop: PI+AFF, 400 nm) per component."""
    grouped: dict[str, dict[str, float | int | bool]] = {name: {} for name, _ in COMPONENTS}
    for path, value in LoopSetup(preset=preset).start_values().items():
        instance, _, variable = path.partition(".")
        grouped[instance][variable] = value
    return grouped


def _format(vtype: str, name: str, value) -> str:
    """``value`` of the variable ``name`` as the text of an SSV value of type ``vtype``
    (``ValueError`` naming the variable and the value if it is not of that type)."""
    if vtype == "Real":
        return repr(checks.number(name, value))
    if vtype == "Integer":
        return str(checks.integer(name, value))
    if vtype == "Boolean":
        return "true" if checks.boolean(name, value) else "false"
    return str(value)


def _units_element(parent_tag: str, names: list[str], units: dict[str, dict[str, str]]) -> ET.Element:
    element = ET.Element(parent_tag)
    for name in sorted(names):
        unit = ET.SubElement(element, _q("ssc", "Unit"), name=name)
        base = {k: units[name][k] for k in _BASE_UNIT_ATTRIBUTES if k in units[name]}
        ET.SubElement(unit, _q("ssc", "BaseUnit"), base)
    return element


def parameter_set_xml(preset: str, component: str, values: dict, interface: FmuInterface) -> bytes:
    """One SSV file: the ``values`` of ``component`` under the FMU's variable names, typed and with units."""
    root = ET.Element(_q("ssv", "ParameterSet"), version="1.0", name=preset,
                      description=f"{component} ({interface.model_name}): preset {preset}, default scenario "
                                  "(PI+AFF, 400 nm rise-return) as model.system.LoopSetup.start_values() gives it")
    used = sorted({unit for n in values if (unit := interface.variables[n].unit)})
    parameters = ET.Element(_q("ssv", "Parameters"))
    for name, value in values.items():
        var = interface.variables.get(name)
        if var is None:
            raise ValueError(f"{interface.model_name} has no variable {name!r}")
        if var.causality not in ("parameter", "input"):
            raise ValueError(f"{interface.model_name}.{name} cannot be parameterized (causality {var.causality})")
        parameter = ET.SubElement(parameters, _q("ssv", "Parameter"), name=name)
        attributes = {"value": _format(var.type, f"{interface.model_name}.{name}", value)}
        if var.type == "Real" and var.unit:
            attributes["unit"] = var.unit
        ET.SubElement(parameter, _q("ssv", var.type), attributes)
    root.append(parameters)
    if used:
        root.append(_units_element(_q("ssv", "Units"), used, interface.units))
    return _serialize(root)


def ssv_path(preset: str, component: str) -> str:
    return f"resources/parameters/{preset}/{component}.ssv"


def ssd_name(preset: str) -> str:
    return "SystemStructure.ssd" if preset == DEFAULT_PRESET else f"{preset}.ssd"


def system_structure_xml(preset: str, interfaces: dict[str, FmuInterface], fmu_names: dict[str, str],
                         presets: list[str]) -> bytes:
    """The SSD of the system with ``preset`` bound to both components."""
    others = ", ".join(f"{ssd_name(p)} ({p})" for p in presets if p != preset)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0", name=SYSTEM_NAME,
                      description=f"Ball-screw drive and its position controller, preset {preset}"
                                  + (f"; variants: {others}" if others else ""),
                      generationTool=f"ballscrew-cosim fmu_build.ssp {_version()}")
    system = ET.SubElement(root, _q("ssd", "System"), name=SYSTEM_NAME,
                           description=", ".join(f"{src} -> {dst}" for src, dst in CONNECTIONS))
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    for name, _ in COMPONENTS:
        interface = interfaces[name]
        component = ET.SubElement(elements, _q("ssd", "Component"), name=name,
                                  type="application/x-fmu-sharedlibrary", source=f"resources/{fmu_names[name]}",
                                  implementation="CoSimulation",
                                  description=f"{interface.model_name} (FMI 2.0 Co-Simulation, guid {interface.guid})")
        connectors = ET.SubElement(component, _q("ssd", "Connectors"))
        for var in interface.variables.values():
            if var.causality not in ("input", "output"):
                continue
            connector = ET.SubElement(connectors, _q("ssd", "Connector"), name=var.name, kind=var.causality)
            attributes = {"unit": var.unit} if var.type == "Real" and var.unit else {}
            ET.SubElement(connector, _q("ssc", var.type), attributes)
            if attributes:
                used_units.add(attributes["unit"])
        bindings = ET.SubElement(component, _q("ssd", "ParameterBindings"))
        ET.SubElement(bindings, _q("ssd", "ParameterBinding"), type="application/x-ssp-parameter-set",
                      source=ssv_path(preset, name))
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for (src, dst) in CONNECTIONS:
        (se, sc), (de, dc) = src.split("."), dst.split(".")
        ET.SubElement(connections, _q("ssd", "Connection"), startElement=se, startConnector=sc,
                      endElement=de, endConnector=dc)
    units = {}
    for interface in interfaces.values():
        units.update(interface.units)
    root.append(_units_element(_q("ssd", "Units"), sorted(used_units), units))
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(START_TIME),
                               stopTime=repr(STOP_TIME))
    annotations = ET.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = ET.SubElement(annotations, _q("ssc", "Annotation"), type="com.opensimulationplatform")
    algorithm = ET.SubElement(annotation, _q("osp", "Algorithm"))
    ET.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(STEP))
    return _serialize(root)


def _version() -> str:
    try:
        from importlib import metadata

        return metadata.version("ballscrew-cosim")
    except Exception:  # pragma: no cover - not installed
        return "unknown"


def _serialize(root: ET.Element) -> bytes:
    for prefix, uri in NS.items():
        ET.register_namespace(prefix, uri)
    raw = ET.tostring(root, encoding="unicode")
    return minidom.parseString(raw).toprettyxml(indent="  ", encoding="UTF-8")


def build_ssp(out_dir: Path, plant_fmu: Path, controller_fmu: Path) -> Path:
    """Write ``out_dir/BallScrewSystem.ssp`` with both FMUs, one SSD per preset and its SSV files,
    published whole (:mod:`.staging`: a reader sees the old archive or the new one, never a part)."""
    with staged(out_dir) as stage:
        return publish(stage, out_dir, [write_ssp(stage, plant_fmu, controller_fmu).name])[0]


def write_ssp(folder: Path, plant_fmu: Path, controller_fmu: Path) -> Path:
    """Write ``folder/BallScrewSystem.ssp`` in place (``folder`` is a stage: see :func:`build_ssp`)."""
    from ..model.params import PRESETS

    fmus = {"plant": Path(plant_fmu), "controller": Path(controller_fmu)}
    interfaces = {name: read_interface(path) for name, path in fmus.items()}
    for name, model in COMPONENTS:
        if interfaces[name].model_name != model:
            raise ValueError(f"{fmus[name]} is {interfaces[name].model_name}, expected {model}")
    fmu_names = {name: f"{model}.fmu" for name, model in COMPONENTS}
    presets = [DEFAULT_PRESET] + sorted(p for p in PRESETS if p != DEFAULT_PRESET)
    entries: list[tuple[str, bytes]] = []
    for preset in presets:
        entries.append((ssd_name(preset), system_structure_xml(preset, interfaces, fmu_names, presets)))
    for name, _ in COMPONENTS:
        entries.append((f"resources/{fmu_names[name]}", fmus[name].read_bytes()))
    for preset in presets:
        values = preset_parameters(preset)
        for name, _ in COMPONENTS:
            entries.append((ssv_path(preset, name), parameter_set_xml(preset, name, values[name], interfaces[name])))
    path = Path(folder) / SSP_NAME
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))  # reproducible archive
            info.compress_type = zipfile.ZIP_STORED if name.endswith(".fmu") else zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, data)
    path.write_bytes(buffer.getvalue())
    return path
