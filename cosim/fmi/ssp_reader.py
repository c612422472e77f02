"""Read an SSP 1.0 archive into the arguments of :func:`.simulate.simulate_system`.

``with read_ssp("dist/BallScrewSystem.ssp", parameter_set="table1") as system:
simulate_system(**system.arguments(step=1e-4))`` runs the archive's system: its components (in the
SSD's element order, the Gauss-Seidel order), connections, the start values of its parameter bindings
and its ``DefaultExperiment`` start and stop times.

What is read, and how:

* the archive is bounded before anything is read (:func:`.fmu.check_archive`: entries, unpacked
  size), no entry may be absolute or climb out with ``..``, and every SSD and SSV file is validated
  against the SSP 1.0 schemas (:func:`.ssp_schema.validate_ssp`) before it is used;
* the system of ``SystemStructure.ssd`` (components, connectors, connections, bindings) is read with
  fmpy's SSP reader (``fmpy.ssp.ssd.handle_system``: the parameter sets of bindings, from SSV files
  or inline); what fmpy does not read (connector types and units, ``DefaultExperiment``, the
  variant SSDs, what is not supported) is read here from the validated XML;
* every component's FMU is extracted into a ``bscosim_ssp_*`` temporary folder, removed by
  :meth:`SspSystem.close`, on a refusal, or when the object is garbage-collected or the process exits
  (``weakref.finalize``, as :class:`.fmu.FmuFile`); the messages about a copy name the archive and
  its entry (:func:`.fmu.label_copy`), not the temporary file;
* start values: SSP 1.0 applies *all* the bindings of an element, later ones overriding earlier ones,
  and a system's bindings (names ``element.variable``) override those of its components. A name that
  matches no variable of the FMU is ignored (the standard says so); a matching one must have the
  variable's type (Real -> float, Integer -> int, Boolean -> bool, String -> str, Enumeration -> the
  item name, or an int if it is written as one) and, if both give a unit, the variable's unit;
* parameter sets: ``parameter_set=None`` is the bindings of ``SystemStructure.ssd``. A name selects
  the SSV parameter sets (``<ssv:ParameterSet name=...>``) of that name bound anywhere in the
  archive's root SSD files (an archive keeps its alternatives in variant SSDs, one per set, since the
  bindings of one element are merged): they replace the default bindings of the components they bind
  (ecos's ``parameter_set``). An unknown name is a ``ValueError`` listing the names available.

Refused in one ``FmuError`` line naming the element (nothing half-understood is run): nested systems,
system-level connectors, signal dictionaries and their references, parameter mappings, connection
transformations, a unit conversion (a connection or a value between different units), components
that are not co-simulation FMUs, sources outside ``resources/``, connections of undeclared connectors,
connectors that are not variables of their FMU or not of its type, values not of the variable's type,
component names holding a ``.``.
"""
from __future__ import annotations

import re
import shutil
import weakref
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from fmpy import read_model_description
from fmpy.model_description import ScalarVariable
from fmpy.ssp.ssd import Parameter, ParameterSet, handle_system
from fmpy.ssp.ssd import ns as NS

from ..files.values import INTEGER
from .errors import FmuError
from .fmu import check_archive, label_copy, one_line
from .interrupt import remove_folder, temporary_folder
from .simulate import SystemSpec
from .ssp_schema import validate_ssp

DEFAULT_SSD = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
_TRANSFORMATIONS = ("LinearTransformation", "BooleanMappingTransformation", "IntegerMappingTransformation",
                    "EnumerationMappingTransformation")


def read_ssp(path: str | Path, parameter_set: str | None = None) -> SspSystem:
    """Read the SSP 1.0 archive ``path`` (module docstring: what is read and what is refused).

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.ssp`` archive.
    parameter_set : str or None, optional
        The name of the parameter sets to apply; ``None``: the bindings of ``SystemStructure.ssd``.

    Returns
    -------
    SspSystem
        Its components (extracted FMUs), connections, start values and experiment times; close it (or
        use it as a context manager) when the run is done.

    Raises
    ------
    FmuError
        For an archive it refuses (one line naming the element; the module docstring lists what).
    ValueError
        For an unknown parameter set (the message lists the available ones).
    """
    return SspSystem(path, parameter_set)


@dataclass(frozen=True)
class _Binding:
    """One parameter set bound in an SSD: to ``component`` (of FMU ``source``), or to the system (``None``)."""

    ssd: str
    component: str | None
    source: str | None
    values: ParameterSet


class SspSystem:
    """An SSP 1.0 archive read (:func:`read_ssp`): its system as data, its FMUs extracted until :meth:`close`.

    Parameters
    ----------
    path : str or pathlib.Path
        The ``.ssp`` archive.
    parameter_set : str or None, optional
        The name of the parameter sets to apply; ``None``: the bindings of ``SystemStructure.ssd``.

    Attributes
    ----------
    path : pathlib.Path
        The archive.
    fmus : dict[str, pathlib.Path]
        Instance name -> its extracted FMU file, in the SSD's element order (the Gauss-Seidel order).
    connections : list[tuple[str, str]]
        ``("a.y", "b.u")`` pairs.
    start_values : dict[str, object]
        The bindings' values by ``instance.variable``, of the variables' types.
    start_time, stop_time : float or None
        The ``DefaultExperiment`` [s], ``None`` without one.
    parameter_sets : tuple[str, ...]
        The names of the parameter sets bound in the archive.
    parameter_set : str or None
        The one applied, ``None`` for the default.

    Raises
    ------
    FmuError
        For an archive it refuses (one line naming the element).
    ValueError
        For an unknown parameter set.
    """

    def __init__(self, path: str | Path, parameter_set: str | None = None) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise FmuError(f"SSP file {str(self.path)!r} is a folder, not an SSP file (a zip archive)")
        if not self.path.is_file():
            raise FmuError(f"SSP file {str(self.path)!r} does not exist")
        check_archive(self.path, "SSP")
        with zipfile.ZipFile(self.path) as z:
            self._names = z.namelist()
        for name in self._names:
            parts = name.split("/")
            if name.startswith("/") or "\\" in name or re.match(r"[A-Za-z]:", name) or ".." in parts:
                raise FmuError(f"{self.path}: the entry {name!r} points outside the archive")
        problems = validate_ssp(self.path)
        if problems:
            more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
            raise FmuError(f"{self.path}: not valid SSP 1.0: {problems[0]}{more}")
        ssds = [DEFAULT_SSD] + sorted(n for n in self._names
                                      if n.endswith(".ssd") and "/" not in n and n != DEFAULT_SSD)
        roots = {name: self._root(name) for name in ssds}
        systems = {name: self._system(name, root) for name, root in roots.items()}
        default = systems[DEFAULT_SSD]
        bindings = [b for name in ssds for b in _bindings(name, systems[name])]
        self.parameter_sets = tuple(sorted({b.values.name for b in bindings}))
        if parameter_set is not None and parameter_set not in self.parameter_sets:
            raise ValueError(f"{self.path}: parameter set {parameter_set!r} is unknown "
                             f"(available: {', '.join(self.parameter_sets) or 'none'})")
        self.parameter_set = parameter_set
        self.start_time, self.stop_time = _experiment(roots[DEFAULT_SSD])
        self.folder = temporary_folder("bscosim_ssp_")
        self._labelled: list[Path] = []
        self._remove = weakref.finalize(self, _remove, self.folder, self._labelled)
        try:
            self.fmus = self._extract([(c.name, c.source) for c in default.elements])
            sources = {c.name: c.source for c in default.elements}
            variables = {name: self._variables(name, sources[name], fmu) for name, fmu in self.fmus.items()}
            self._check_connectors(roots[DEFAULT_SSD], variables)
            self.connections = self._connections(roots[DEFAULT_SSD], default)
            self.start_values = self._start_values(bindings, parameter_set, sources, variables)
        except BaseException:
            self.close()
            raise

    # -- the XML ------------------------------------------------------------------------------------
    def _refuse(self, where: str, what: str) -> FmuError:
        return FmuError(f"{self.path}: {where}: {what}")

    def _root(self, ssd: str) -> Any:
        """The validated SSD ``ssd`` parsed with lxml (the tree fmpy's reader takes), with entities off
        (already refused by the validation) and no network."""
        from lxml import etree

        with zipfile.ZipFile(self.path) as z:
            text = z.read(ssd)
        return etree.fromstring(text, etree.XMLParser(resolve_entities=False, no_network=True))

    def _system(self, ssd: str, root: Any) -> Any:
        """fmpy's ``System`` of ``ssd``, after refusing what it may not contain (fmpy would read nested
        systems, signal dictionaries and parameter mappings from any entry, unchecked)."""
        system = root.find("ssd:System", NS)
        where = f"{ssd}: system {system.get('name')!r}"
        for tag, what in (("ssd:Connectors/ssd:Connector", "system-level connectors"),
                          ("ssd:SignalDictionaries/ssd:SignalDictionary", "signal dictionaries")):
            if system.find(tag, NS) is not None:
                raise self._refuse(where, f"{what} are not supported")
        self._check_bindings(where, system)
        names: set[str] = set()
        for element in system.find("ssd:Elements", NS) if system.find("ssd:Elements", NS) is not None else ():
            tag = element.tag.split("}")[1]
            label = f"{ssd}: {tag} {element.get('name')!r}"
            if element.get("name") in names:
                raise self._refuse(label, "a second element of that name")
            names.add(element.get("name"))
            if "." in element.get("name"):
                raise self._refuse(label, "a component name may not hold '.' (the master names a variable "
                                          "instance.variable, split at the first '.')")
            if tag != "Component":
                raise self._refuse(label, "nested systems and signal dictionary references are not supported")
            if element.get("type", FMU_TYPE) != FMU_TYPE:
                raise self._refuse(label, f"type {element.get('type')!r} is not supported (only {FMU_TYPE})")
            if element.get("implementation") == "ModelExchange":
                raise self._refuse(label, "implementation 'ModelExchange' is not supported (only co-simulation)")
            self._resource(label, element.get("source"))
            self._check_bindings(label, element)
        for connection in system.iterfind("ssd:Connections/ssd:Connection", NS):
            for child in connection:
                if child.tag.split("}")[1] in _TRANSFORMATIONS:
                    raise self._refuse(f"{ssd}: connection {_ends(connection)}",
                                       f"{child.tag.split('}')[1]} (a unit or value conversion) is not supported")
        return handle_system(system, str(self.path))

    def _check_bindings(self, where: str, element: Any) -> None:
        for binding in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if binding.get("type", PARAMETER_SET_TYPE) != PARAMETER_SET_TYPE:
                raise self._refuse(where, f"parameter binding type {binding.get('type')!r} is not supported "
                                          f"(only {PARAMETER_SET_TYPE})")
            if binding.find("ssd:ParameterMapping", NS) is not None:
                raise self._refuse(where, "parameter mappings are not supported")
            if binding.get("prefix"):
                raise self._refuse(where, f"parameter binding prefix {binding.get('prefix')!r} is not supported")
            if binding.get("source") is not None:
                self._resource(where, binding.get("source"))
            elif binding.find("ssd:ParameterValues/ssv:ParameterSet", NS) is None:
                raise self._refuse(where, "a parameter binding without a source or an inline ssv:ParameterSet")

    def _resource(self, where: str, source: str) -> None:
        """Refuse a source outside the archive's ``resources/`` folder (the validation has checked
        that it is an entry of the archive)."""
        parts = PurePosixPath(source).parts
        if len(parts) < 2 or parts[0] != "resources":
            raise self._refuse(where, f"source {source!r} is not in the archive's resources/ folder")

    # -- the components -----------------------------------------------------------------------------
    def _extract(self, components: list[tuple[str, str]]) -> dict[str, Path]:
        """Each component's FMU copied out of the archive (once per source) into :attr:`folder`."""
        paths: dict[str, Path] = {}
        fmus = {}
        with zipfile.ZipFile(self.path) as z:
            for name, source in components:
                if source not in paths:
                    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", PurePosixPath(source).name)[:100]
                    paths[source] = self.folder / f"{len(paths)}_{safe}"
                    with z.open(source) as src, open(paths[source], "wb") as dst:
                        shutil.copyfileobj(src, dst)
                    label_copy(paths[source], f"{self.path}: {source}")
                    self._labelled.append(paths[source])
                fmus[name] = paths[source]
        return fmus

    def _variables(self, component: str, source: str, fmu: Path) -> dict[str, ScalarVariable]:
        """The variables of ``component``'s FMU (archive entry ``source``, extracted to ``fmu``); the
        refusals name the component and the entry, not the temporary copy."""
        where = f"component {component!r} ({source})"
        check_archive(fmu, where=f"{self.path}: {where}")
        try:
            return {v.name: v for v in read_model_description(str(fmu)).modelVariables}
        except Exception as exc:  # fmpy raises plain Exceptions for bad archives and XML
            raise self._refuse(where, f"not a valid FMU ({one_line(str(exc))[:300]})") from None

    def _check_connectors(self, root: Any, variables: dict[str, dict[str, ScalarVariable]]) -> None:
        for component in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
            name = component.get("name")
            for connector in component.iterfind("ssd:Connectors/ssd:Connector", NS):
                label = f"connector {name}.{connector.get('name')}"
                variable = variables[name].get(connector.get("name"))
                if variable is None:
                    raise self._refuse(label, f"the FMU of {name!r} has no such variable")
                ctype, unit = _connector_type(connector)
                if ctype is not None and ctype != variable.type:
                    raise self._refuse(label, f"declared {ctype}, the FMU's variable is {variable.type}")
                self._check_unit(label, unit, variable)

    def _connections(self, root: Any, system: Any) -> list[tuple[str, str]]:
        """``("a.y", "b.u")`` per connection of declared connectors; refused between different units
        (unless ``suppressUnitConversion``)."""
        declared = {}
        for component in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
            for connector in component.iterfind("ssd:Connectors/ssd:Connector", NS):
                declared[f"{component.get('name')}.{connector.get('name')}"] = _connector_type(connector)[1]
        out = []
        elements = root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)
        for connection, element in zip(system.connections, elements, strict=False):
            ends = (f"{connection.startElement}.{connection.startConnector}",
                    f"{connection.endElement}.{connection.endConnector}")
            label = f"{DEFAULT_SSD}: connection {ends[0]} -> {ends[1]}"
            for end in ends:
                if end not in declared:
                    raise self._refuse(label, f"{end} is not a connector of a component")
            units = {declared[end] for end in ends}
            if None not in units and len(units) > 1 and element.get("suppressUnitConversion") != "true":
                raise self._refuse(label, f"units {declared[ends[0]]} and {declared[ends[1]]} differ "
                                          "(unit conversions are not supported)")
            out.append(ends)
        return out

    # -- the start values ---------------------------------------------------------------------------
    def _start_values(self, bindings: list[_Binding], name: str | None, components: dict[str, str],
                      variables: dict[str, dict[str, ScalarVariable]]) -> dict[str, object]:
        """The default SSD's bindings, or with ``name`` the parameter sets of that name, replacing the
        default values of the components they bind."""
        values = self._values([b for b in bindings if b.ssd == DEFAULT_SSD], variables)
        if name is None:
            return {f"{c}.{v}": value for (c, v), value in values.items()}
        selected = [b for b in bindings if b.values.name == name]
        for b in selected:
            if b.component is not None and components.get(b.component) != b.source:
                raise self._refuse(f"{b.ssd}: component {b.component!r} ({b.source})",
                                   f"{DEFAULT_SSD} has no component of that name and source")
        chosen = self._values(selected, variables)
        bound = {b.component for b in selected} | {c for c, _ in chosen}
        values = {key: value for key, value in values.items() if key[0] not in bound} | chosen
        return {f"{c}.{v}": value for (c, v), value in values.items()}

    def _values(self, bindings: list[_Binding], variables: dict[str, dict[str, ScalarVariable]]
                ) -> dict[tuple[str, str], object]:
        """``(component, variable) -> value`` of ``bindings``: component-level ones in order, then
        system-level ones (which take precedence, SSP 1.0); names matching no variable are ignored
        (SSP 1.0, ``TParameterBindings``)."""
        values: dict[tuple[str, str], object] = {}
        for system_level in (False, True):
            for b in bindings:
                if (b.component is None) != system_level:
                    continue
                for p in b.values.parameters:
                    key = (b.component, p.name) if b.component is not None else tuple(p.name.split(".", 1))
                    var = variables.get(key[0], {}).get(key[-1]) if len(key) == 2 else None
                    if var is not None:
                        values[key] = self._typed(b, ".".join(key), p, var)
        return values

    def _typed(self, binding: _Binding, name: str, p: Parameter, var: ScalarVariable) -> object:
        """``p``'s value as the Python value of ``var``'s type (refused if the types or units differ)."""
        label = f"{binding.ssd}: parameter set {binding.values.name!r}: {name}"
        if p.type != var.type:
            raise self._refuse(label, f"the value {p.value!r} is {p.type}, the variable is {var.type}")
        self._check_unit(label, p.unit, var)
        text = p.value.strip() if p.type != "String" else p.value
        if p.type == "Real":
            return float(text)
        if p.type == "Integer":
            return int(text)
        if p.type == "Boolean":
            return text in ("true", "1")
        if p.type == "Enumeration":
            return int(text) if INTEGER.fullmatch(text) else text
        return text

    def _check_unit(self, label: str, unit: str | None, var: ScalarVariable) -> None:
        fmu_unit = var.unit or (var.declaredType.unit if var.declaredType is not None else None)
        if unit and fmu_unit and unit != fmu_unit:
            raise self._refuse(label, f"unit {unit!r}, the FMU's variable is in {fmu_unit!r} "
                                      "(unit conversions are not supported)")

    # -- use ----------------------------------------------------------------------------------------
    def system(self) -> SystemSpec:
        """The archive's system: its components, connections, start values and experiment times.

        Returns
        -------
        SystemSpec
            For :func:`.simulate.run_system` through :meth:`~.simulate.SystemSpec.arguments`, or to extend.
        """
        return SystemSpec(dict(self.fmus), tuple(self.connections), dict(self.start_values),
                          start_time=self.start_time, stop_time=self.stop_time)

    def arguments(self, **overrides: Any) -> dict[str, object]:
        """The keyword arguments of :func:`.simulate.simulate_system` for this system, with overrides.

        Parameters
        ----------
        **overrides : Any
            Fields of :class:`~.simulate.SystemSpec` (e.g. ``step=1e-4``), added as
            :meth:`.simulate.SystemSpec.extended` adds them; one of ``None`` keeps the SSP's value.

        Returns
        -------
        dict[str, object]
            The fields that differ from their defaults, by name.

        Raises
        ------
        ConfigError
            For an override of a wrong type (one line naming it).
        """
        return self.system().extended(**overrides).arguments()

    def close(self) -> None:
        """Remove the extracted FMUs (once; later calls do nothing); call after the run."""
        self._remove()

    def __enter__(self) -> SspSystem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _remove(folder: Path, copies: list[Path]) -> None:
    """Remove ``folder`` and forget the names of the FMU ``copies`` in it (:func:`.fmu.label_copy`)."""
    for copy in copies:
        label_copy(copy, None)
    remove_folder(folder)


def _bindings(ssd: str, system: Any) -> list[_Binding]:
    """The parameter sets bound in ``system`` of ``ssd``, in document order."""
    out = [_Binding(ssd, None, None, ps) for b in system.parameterBindings for ps in b.parameterValues]
    for c in system.elements:
        out += [_Binding(ssd, c.name, c.source, ps) for b in c.parameterBindings for ps in b.parameterValues]
    return out


def _ends(connection: Any) -> str:
    return (f"{connection.get('startElement')}.{connection.get('startConnector')} -> "
            f"{connection.get('endElement')}.{connection.get('endConnector')}")


def _connector_type(connector: Any) -> tuple[str | None, str | None]:
    """The connector's declared type (``Real``, ..., ``None`` if not declared) and unit."""
    for child in connector:
        if child.tag.startswith(f"{{{NS['ssc']}}}"):
            return child.tag.split("}")[1], child.get("unit")
    return None, None


def _experiment(root: Any) -> tuple[float | None, float | None]:
    """``DefaultExperiment`` ``startTime`` and ``stopTime`` [s] (``None`` where not given)."""
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is None:
        return None, None
    start, stop = (None if experiment.get(a) is None else float(experiment.get(a)) for a in ("startTime", "stopTime"))
    return start, stop
