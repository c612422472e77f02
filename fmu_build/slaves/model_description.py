"""Post-processing of the modelDescription pythonfmu writes: units with ``UnitDefinitions`` (base-unit
exponents, display units nm and urad) and ``ModelStructure`` with the outputs' direct input
dependencies and the ``InitialUnknowns``.
"""
from __future__ import annotations

from xml.etree.ElementTree import Element, SubElement

from .variables import Var

# Base-unit exponents (kg, m, s, rad) of every unit our FMUs use, and display units (factor).
UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m": {"m": 1},
    "m/rad": {"m": 1, "rad": -1},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "kg.m2": {"kg": 1, "m": 2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m.s2/rad": {"kg": 1, "m": 2, "rad": -1},
    "N.m/(rad.s)": {"kg": 1, "m": 2, "s": -3, "rad": -1},
    "rad.s/(N.m)": {"kg": -1, "m": -2, "s": 3, "rad": 1},
    "N.m/(rad3.s)": {"kg": 1, "m": 2, "s": -3, "rad": -3},
    "N.m.s/rad3": {"kg": 1, "m": 2, "s": -1, "rad": -3},
    "N.m.s3/rad3": {"kg": 1, "m": 2, "s": 1, "rad": -3},
}
DISPLAY_UNITS: dict[str, tuple[str, float]] = {"m": ("nm", 1e9), "rad": ("urad", 1e6)}


def child(parent: Element, tag: str) -> Element:
    """The first ``tag`` child of ``parent``; ``ValueError`` naming both if there is none."""
    found = parent.find(tag)
    if found is None:
        raise ValueError(f"modelDescription: <{parent.tag}> has no <{tag}>")
    return found


def attribute(element: Element, name: str) -> str:
    """The attribute ``name`` of ``element``; ``ValueError`` naming both if it is missing."""
    value = element.get(name)
    if value is None:
        raise ValueError(f"modelDescription: <{element.tag}> has no {name} attribute")
    return value


def complete(root: Element, variables: tuple[Var, ...]) -> Element:
    """``root`` (pythonfmu's ``fmiModelDescription``) with units and ModelStructure of ``variables``."""
    _write_units(root, {v.name: v for v in variables})
    _write_structure(root, variables)
    return root


def _write_units(root: Element, by_name: dict[str, Var]) -> None:
    """The unit (and display unit) of each variable, and the UnitDefinitions of the units used."""
    used = set()
    for sv in child(root, "ModelVariables"):
        var = by_name[attribute(sv, "name")]
        if var.unit is not None:
            typed = sv[0]
            typed.set("unit", var.unit)
            used.add(var.unit)
            if var.unit in DISPLAY_UNITS:
                typed.set("displayUnit", DISPLAY_UNITS[var.unit][0])
    units = Element("UnitDefinitions")
    for name in sorted(used):
        unit = SubElement(units, "Unit", name=name)
        SubElement(unit, "BaseUnit", {k: str(e) for k, e in UNITS[name].items()})
        if name in DISPLAY_UNITS:
            display, factor = DISPLAY_UNITS[name]
            SubElement(unit, "DisplayUnit", name=display, factor=repr(factor))
    root.insert(list(root).index(child(root, "CoSimulation")) + 1, units)


def _write_structure(root: Element, variables: tuple[Var, ...]) -> None:
    """ModelStructure: Outputs with their direct input dependencies, and InitialUnknowns."""
    structure = child(root, "ModelStructure")
    for old in list(structure):
        structure.remove(old)
    index = {v.name: i + 1 for i, v in enumerate(variables)}
    outputs = [v for v in variables if v.causality == "output"]
    if not outputs:
        return
    out_node = SubElement(structure, "Outputs")
    init_node = SubElement(structure, "InitialUnknowns")
    for v in outputs:
        deps = " ".join(str(index[d]) for d in v.depends_on)
        SubElement(out_node, "Unknown", index=str(index[v.name]), dependencies=deps)
        SubElement(init_node, "Unknown", index=str(index[v.name]))
